// Command mux: u_tot = u + delta_u, with delta_u played from the adapter's latest tape.
//
// The C++ counterpart of robot_sim/command_mux.py, written from its rules (tests/test_bridge.py
// runs both on the same tapes and requires the same commands). Step k of a tape applies during
// [answers_utime + k * step_s, answers_utime + (k + 1) * step_s) on the robot clock (us). The
// latest accepted tape keeps playing while the next one is late; once the robot clock passes its
// last step it expires and the robot runs on u alone. Tapes with non-finite values, |delta_u|
// beyond the limit, too many steps, a bad step length or a start in the robot's future are
// rejected and counted. Pure logic: no LCM, no clock.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "cheetah_bridge/safety_limits.hpp"

namespace cheetah_bridge {

constexpr int kCommandSize = 3;  // [omega_z rad/s, v_x m/s, v_y m/s], heading frame
constexpr int64_t kNoTape = -1;  // tape_sequence and tape_step when nothing is played
constexpr int64_t kMicrosecondsPerSecond = 1000000;

using Command = std::array<double, kCommandSize>;

struct CommandMuxConfig {
  Command max_delta_u = safety_yaml::max_delta_u;  // largest |delta_u| per component: rad/s, m/s, m/s (safety.yaml)
  int64_t max_tape_steps = 200;        // longer tapes are rejected (command_tape_t::MAX_STEPS)
  double max_step_s = 1.0;             // longest accepted tape step, s
};

// An adapter tape as the robot sees it (decoded command_tape_t).
struct CommandTape {
  int64_t sequence = 0;          // tape number; a repeated answer keeps the number
  int64_t answers_sequence = 0;  // robot_state_t.sequence this tape answers
  int64_t answers_utime = 0;     // robot clock of that state, us: start of step 0
  double step_s = 0.0;           // length of one step, s
  std::vector<Command> delta_u;  // offsets per step [rad/s, m/s, m/s], heading frame
  int policy = 0;                // command_tape_t::POLICY_*
};

// What the mux did with an offered tape. BAD_SHAPE exists in the Python mux for arrays that are
// not (N, 3); a std::vector<Command> cannot be mis-shaped, so this mux never returns it.
enum class TapeOutcome {
  kAccepted,
  kDuplicate,  // same tape again (answer to a resent state): ignored, not an error
  kStale,      // answers an older state than the tape being played
  kFromFuture, // starts after the robot's current time
  kNonFinite,
  kBeyondLimit,
  kTooManySteps,
  kBadStep,
  kBadShape,
};

// The Python enum's value ("accepted", "from_future", ...).
const char* outcome_name(TapeOutcome outcome);
// NON_FINITE, BEYOND_LIMIT, TOO_MANY_STEPS, BAD_STEP, BAD_SHAPE: these set tape_rejected.
bool is_validation_failure(TapeOutcome outcome);

// The command of one control tick and where it came from.
struct MuxOutput {
  Command command_total{};  // u + delta_u
  Command delta_u{};        // zeros unless a tape plays
  int64_t tape_sequence = kNoTape;
  int64_t tape_step = kNoTape;
  bool tape_playing = false;
  bool tape_expired = false;   // the last tape ran out and no newer one came
  bool tape_rejected = false;  // the last tape offered failed validation
};

// Element-wise a + b.
Command add(const Command& a, const Command& b);

class CommandMux {
 public:
  // Throws std::invalid_argument when a limit is negative.
  explicit CommandMux(CommandMuxConfig config = {});

  // Validate tape at robot time now_us; make it current if it is good and newer.
  TapeOutcome offer(const CommandTape& tape, int64_t now_us);
  // The command for the control tick starting at robot time now_us.
  MuxOutput command(const Command& command_operator, int64_t now_us);
  // Forget the current tape (counters are kept).
  void reset();

  const std::optional<CommandTape>& current_tape() const { return tape_; }
  const CommandMuxConfig& config() const { return config_; }
  // Offered tapes per outcome, and tapes that ran out.
  const std::map<TapeOutcome, int64_t>& outcomes() const { return outcomes_; }
  int64_t expirations() const { return expirations_; }

 private:
  TapeOutcome check(const CommandTape& tape, int64_t now_us) const;

  CommandMuxConfig config_;
  std::optional<CommandTape> tape_;
  int64_t step_us_ = 0;
  bool expired_ = false;
  bool last_rejected_ = false;
  std::map<TapeOutcome, int64_t> outcomes_;
  int64_t expirations_ = 0;
};

// Python's round() of step_s in microseconds: nearest, ties to even.
int64_t step_microseconds(double step_s);
// Python's a // b for b > 0: rounds towards minus infinity.
int64_t floor_divide(int64_t numerator, int64_t denominator);

}  // namespace cheetah_bridge
