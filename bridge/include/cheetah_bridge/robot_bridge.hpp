// The robot side of the adapter link, for a Cheetah-Software controller: one call per control tick.
//
// BridgeCore is the logic with no LCM: it takes received bytes (tapes, operator commands) and,
// once per tick, the estimator fields, the gait's contact phases, the operator command and the
// robot clock; it returns the command to execute and the robot_state_t to publish. It plays
// tapes as robot_sim/robot_loop.py does: tapes go through the safe mux at the clock of the
// latest tick run, an operator e-stop latches (zero command, tapes ignored), and the published
// status and flags follow the same precedence (fallen, e-stop, operator timeout, safety fallback,
// controller). With OperatorSource::kLcm the operator command u is the latest operator_command
// received, watched as robot_sim/operator_watchdog.py watches it in real time: after
// safety.operator_timeout_s of silence u ramps to zero, tapes are dropped and ignored and the
// status is STATUS_OPERATOR_TIMEOUT until a command comes again. With kTickInput (the default) u
// is TickInput::command_operator, e.g. the RC's, and the controller owns what a lost remote does.
// RobotBridge adds the LCM endpoint: it publishes robot_state_t on adapter_state and receives
// command_tape_t on adapter_tape and velocity_command_t on operator_command.
//
// One difference from the simulator, by construction: the safety checker sees the estimate
// passed to this tick. The simulator's estimator runs inside its physics step, so its loop
// checks the previous tick's estimate; on Cheetah-Software the estimator runs before the
// controller, so this tick's estimate is the latest one before control.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <string>
#include <utility>

#include "cheetah_bridge/command_mux.hpp"
#include "cheetah_bridge/operator_watchdog.hpp"
#include "cheetah_bridge/safety.hpp"
#include "cheetah_bridge/wire.hpp"
#include "cheetah_lcm/robot_state_t.hpp"

namespace lcm {
class LCM;
class ReceiveBuffer;
}  // namespace lcm

namespace cheetah_bridge {

constexpr int kNumLegs = 4;  // FR, FL, HR, HL (Cheetah-Software's leg order)

// What the locomotion controller says it is doing.
enum class ControllerStatus { kOk, kStandingUp, kFallen };

// Where the operator command u comes from.
enum class OperatorSource {
  kTickInput,  // TickInput::command_operator (the controller's remote); no watchdog here
  kLcm,        // the latest velocity_command_t on operator_command (zero before the first); watched in real time
};

struct BridgeConfig {
  std::string lcm_url = "udpm://239.255.76.67:7667?ttl=0";
  CommandMuxConfig mux;
  SafetyConfig safety;
  int8_t clock_mode = cheetah_lcm::robot_state_t::CLOCK_REAL_TIME;  // CLOCK_LOCKSTEP for a lockstep replay
  bool receive_every_tick = true;  // RobotBridge::tick handles queued messages first (false: call receive())
  OperatorSource operator_source = OperatorSource::kTickInput;
};

struct TickInput {
  int64_t utime = 0;                  // robot clock, us; must only increase
  Estimate estimate;                  // the state estimator's result of this tick
  std::array<double, kNumLegs> contact_phase{};    // paper's phase: 0 mid-swing, 0.5 mid-stance, [0, 1)
  std::array<double, kNumLegs> stance_progress{};  // 0 -> 1 over stance, 0 in swing
  Command command_operator{};         // operator u [yaw rate rad/s, v_x m/s, v_y m/s], heading frame (kTickInput)
  ControllerStatus status = ControllerStatus::kOk;
  bool deadline_overrun = false;      // a control deadline overran since the last tick
  bool estop = false;                 // the controller's own e-stop (latched like FLAG_ESTOP)
};

struct TickOutput {
  Command command{};      // what the controller runs: u + delta_u (zeros after an e-stop)
  MuxOutput playback;     // the tape played this tick
  int8_t status = 0;      // robot_state_t::STATUS_*
  int32_t flags = 0;      // robot_state_t::FLAG_*
  bool estop = false;     // latched e-stop: the controller should stand down (damped, passive)
  bool operator_timeout = false;  // the operator watchdog has tripped: u is ramping (or ramped) to zero
  Command command_operator{};     // the u run this tick (after the watchdog), as published
  int64_t sequence = 0;   // robot_state_t.sequence of this tick
};

class BridgeCore {
 public:
  explicit BridgeCore(const BridgeConfig& config);

  // Received command_tape_t bytes: the mux outcome name, "ignored_estop", "ignored_operator_timeout",
  // "ignored_fallback", or "bad_<kind>" for a packet that did not decode.
  std::string receive_tape(const void* data, size_t size);
  // Received velocity_command_t bytes: "ok" (an e-stop flag latches) or "bad_<kind>".
  std::string receive_operator(const void* data, size_t size);
  // One control tick: the command to execute, and the state to publish in *message. Throws
  // std::invalid_argument when utime does not increase or (kTickInput) the operator command is not finite.
  TickOutput tick(const TickInput& input, cheetah_lcm::robot_state_t* message);

  const SafeMux& safe_mux() const { return safe_mux_; }
  const OperatorWatchdog& watchdog() const { return watchdog_; }
  bool estopped() const { return estop_; }
  int64_t latest_answer() const { return latest_answer_; }  // highest answers_sequence of a decoded tape
  const std::optional<OperatorCommand>& latest_operator() const { return operator_; }
  // Bad and rejected messages per (channel, kind), as the Python robot counts them.
  const std::map<std::pair<std::string, std::string>, int64_t>& bad_input() const { return bad_input_; }

 private:
  void record_bad(const std::string& channel, const std::string& kind) { ++bad_input_[{channel, kind}]; }
  Command operator_command(const TickInput& input) const;

  BridgeConfig config_;
  SafeMux safe_mux_;
  OperatorWatchdog watchdog_;
  bool estop_ = false;
  int64_t now_us_ = 0;  // clock of the latest tick run: tapes are offered at it
  int64_t sequence_ = 0;
  int64_t latest_answer_ = -1;
  std::optional<OperatorCommand> operator_;
  std::map<std::pair<std::string, std::string>, int64_t> bad_input_;
};

// robot_state_t::STATUS_* of a tick; the precedence of robot_sim/robot_loop.py's _status.
int8_t wire_status(ControllerStatus controller, bool estop, bool fallback, bool operator_timeout = false);
// robot_state_t::flags of a tick.
int32_t state_flags(const MuxOutput& playback, bool resent, bool overrun);

class RobotBridge {
 public:
  // Opens the LCM URL; throws std::runtime_error naming it when LCM cannot start.
  explicit RobotBridge(const BridgeConfig& config);
  ~RobotBridge();
  RobotBridge(const RobotBridge&) = delete;
  RobotBridge& operator=(const RobotBridge&) = delete;

  // One control tick: handle queued messages (if receive_every_tick), compute, publish the state.
  TickOutput tick(const TickInput& input);
  // Handle messages: wait up to timeout_ms for the first, then every queued one. Returns the count.
  int receive(int timeout_ms);
  // Publish the last state again, flagged FLAG_RESENT (lockstep replay only).
  void resend_last_state();

  const BridgeCore& core() const { return core_; }
  int64_t published() const { return published_; }

 private:
  void on_tape(const lcm::ReceiveBuffer* buffer, const std::string& channel);
  void on_operator(const lcm::ReceiveBuffer* buffer, const std::string& channel);
  void publish(const cheetah_lcm::robot_state_t& message);

  BridgeConfig config_;
  std::unique_ptr<lcm::LCM> lcm_;
  BridgeCore core_;
  cheetah_lcm::robot_state_t last_state_;
  bool have_state_ = false;
  int64_t published_ = 0;
};

}  // namespace cheetah_bridge
