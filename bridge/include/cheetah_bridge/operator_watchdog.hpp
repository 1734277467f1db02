// Operator watchdog: the C++ counterpart of robot_sim/operator_watchdog.py, written from its rules
// (tests/test_bridge.py plays the same events through both and requires the same bits).
//
// Armed by the first operator command. When none has been heard for more than timeout_s of robot
// time, it trips: from the tick that notices, each axis of the last command falls linearly towards
// zero at the configured deceleration and stays there (the gait trots in place). A fresh command
// clears it at once. Pure logic: robot time (us) is an argument.
#pragma once

#include <cstdint>
#include <optional>

#include "cheetah_bridge/command_mux.hpp"
#include "cheetah_bridge/safety_limits.hpp"

namespace cheetah_bridge {

struct OperatorWatchdogConfig {
  bool enabled = true;      // false: never trips (lockstep replays, a controller-owned remote)
  double timeout_s = safety_yaml::operator_timeout_s;  // s of robot time without an operator command; 0: off
  Command deceleration = safety_yaml::operator_stop_deceleration;  // ramp to zero: rad/s^2, m/s^2, m/s^2 (> 0)
};

// Each axis of start moved towards zero by deceleration * elapsed_s, stopping at zero.
Command ramp_to_zero(const Command& start, const Command& deceleration, double elapsed_s);

class OperatorWatchdog {
 public:
  // Throws std::invalid_argument when the timeout is negative or a deceleration is not positive.
  explicit OperatorWatchdog(OperatorWatchdogConfig config = {});
  // An operator command arrived at robot time now_us: armed, and cleared if it had tripped.
  void heard(int64_t now_us);
  // The operator command to run at now_us: operator itself, or its ramp to zero after a silence.
  Command command(const Command& operator_command, int64_t now_us);

  bool tripped() const { return tripped_; }
  int64_t trips() const { return trips_; }
  bool armed() const { return heard_us_.has_value(); }

 private:
  bool enabled_;
  int64_t timeout_us_;
  Command deceleration_;
  std::optional<int64_t> heard_us_;
  bool tripped_ = false;
  int64_t trips_ = 0;
  int64_t tripped_us_ = 0;
  Command last_command_{};
};

}  // namespace cheetah_bridge
