#include "cheetah_bridge/operator_watchdog.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace cheetah_bridge {

Command ramp_to_zero(const Command& start, const Command& deceleration, double elapsed_s) {
  Command out{};
  for (int i = 0; i < kCommandSize; ++i) {
    out[i] = std::copysign(std::max(std::fabs(start[i]) - deceleration[i] * elapsed_s, 0.0), start[i]);
  }
  return out;
}

OperatorWatchdog::OperatorWatchdog(OperatorWatchdogConfig config)
    : timeout_us_(step_microseconds(config.timeout_s)), deceleration_(config.deceleration) {
  if (!(config.timeout_s >= 0.0)) throw std::invalid_argument("operator_timeout_s must not be negative");
  for (double rate : deceleration_) {
    if (!(std::isfinite(rate) && rate > 0.0)) {
      throw std::invalid_argument("operator_stop_deceleration must be 3 positive finite rates");
    }
  }
  enabled_ = config.enabled && timeout_us_ > 0;
}

void OperatorWatchdog::heard(int64_t now_us) {
  heard_us_ = now_us;
  tripped_ = false;
}

Command OperatorWatchdog::command(const Command& operator_command, int64_t now_us) {
  if (!enabled_ || !heard_us_ || now_us - *heard_us_ <= timeout_us_) return operator_command;
  if (!tripped_) {
    tripped_ = true;
    ++trips_;
    tripped_us_ = now_us;
    last_command_ = operator_command;
  }
  const double elapsed_s = static_cast<double>(now_us - tripped_us_) / static_cast<double>(kMicrosecondsPerSecond);
  return ramp_to_zero(last_command_, deceleration_, elapsed_s);
}

}  // namespace cheetah_bridge
