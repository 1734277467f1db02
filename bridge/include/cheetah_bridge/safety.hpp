// Robot-side safety checker and the safe mux: the C++ counterpart of robot_sim/safety.py.
//
// The state is checked before control (finite estimate, roll, pitch) and the played offset
// after the mux (per-axis limit, rate away from zero). On any failure the robot is in fallback:
// the tape is dropped, offered tapes are ignored and the operator command runs alone; fallback
// ends once no rule has failed for hold_s. Pure logic: time is an argument. The limits' defaults
// are config/safety.yaml's, through the generated safety_limits.hpp: one source for both robot sides.
#pragma once

#include <optional>

#include "cheetah_bridge/command_mux.hpp"
#include "cheetah_bridge/safety_limits.hpp"

namespace cheetah_bridge {

// The estimator fields of Cheetah-Software's state_estimator_lcmt, in doubles.
struct Estimate {
  std::array<double, 3> p{};           // body position, world frame, m
  std::array<double, 3> vWorld{};      // body velocity, world frame, m/s
  std::array<double, 3> vBody{};       // body velocity, body frame, m/s
  std::array<double, 3> rpy{};         // roll, pitch, yaw (ZYX), rad
  std::array<double, 3> omegaBody{};   // angular velocity, body frame, rad/s
  std::array<double, 3> omegaWorld{};  // angular velocity, world frame, rad/s
  std::array<double, 4> quat{1.0, 0.0, 0.0, 0.0};  // body to world (w, x, y, z)
};

enum class SafetyReason { kNonFiniteEstimate, kRoll, kPitch, kDeltaULimit, kDeltaURate };

// The Python enum's value ("roll beyond limit", ...).
const char* reason_text(SafetyReason reason);

struct SafetyConfig {
  bool enabled = safety_yaml::enabled;                    // false: no checks, never in fallback
  double max_roll_rad = safety_yaml::max_roll_rad;        // |roll| of the estimate, rad
  double max_pitch_rad = safety_yaml::max_pitch_rad;      // |pitch| of the estimate, rad
  Command max_delta_u = safety_yaml::max_delta_u;         // |du| per axis: rad/s, m/s, m/s
  Command max_delta_u_step = safety_yaml::max_delta_u_step;  // |du change| per tick, away from zero
  double hold_s = safety_yaml::hold_s;                    // s without any failure before tapes play again
  // Operator watchdog (operator_watchdog.hpp), for an operator on LCM in real time: no command for this
  // long (s, robot time) ramps u to zero at operator_stop_deceleration (rad/s^2, m/s^2, m/s^2); 0 turns it off.
  double operator_timeout_s = safety_yaml::operator_timeout_s;
  Command operator_stop_deceleration = safety_yaml::operator_stop_deceleration;
};

// The state rules: a finite estimate, then roll and pitch.
std::optional<SafetyReason> check_state(const SafetyConfig& config, const Estimate& estimate);
// The command rules on the played offset: per-axis limits, then the rate away from zero.
std::optional<SafetyReason> check_command(const SafetyConfig& config, const Command& delta_u,
                                          const Command& previous_delta_u);

class SafetyChecker {
 public:
  explicit SafetyChecker(SafetyConfig config = {});
  // The offset to play this tick: delta_u if every rule passes and not in fallback, else zeros.
  Command check(double time_s, const Estimate* estimate, const Command& delta_u);
  void reset();

  bool fallback() const { return fallback_; }
  std::optional<SafetyReason> reason() const { return reason_; }
  int64_t failures() const { return failures_; }  // ticks that entered fallback

 private:
  SafetyConfig config_;
  bool fallback_ = false;
  std::optional<SafetyReason> reason_;
  double last_failure_s_ = 0.0;
  Command previous_delta_u_{};
  int64_t failures_ = 0;
};

// The command mux followed by the safety checker.
class SafeMux {
 public:
  SafeMux(CommandMuxConfig mux_config, SafetyConfig safety_config);
  // Offer a tape to the mux; ignored (nullopt) in fallback.
  std::optional<TapeOutcome> offer(const CommandTape& tape, int64_t now_us);
  // The mux's command with the checker applied; in fallback the tape is dropped.
  MuxOutput command(const Command& command_operator, int64_t now_us, const Estimate* estimate);
  // Forget the current tape (the operator watchdog drops it).
  void drop_tape() { mux_.reset(); }

  bool fallback() const { return checker_.fallback(); }
  const CommandMux& mux() const { return mux_; }
  const SafetyChecker& checker() const { return checker_; }

 private:
  CommandMux mux_;
  SafetyChecker checker_;
};

}  // namespace cheetah_bridge
