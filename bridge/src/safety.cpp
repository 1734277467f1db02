#include "cheetah_bridge/safety.hpp"

#include <cmath>

namespace cheetah_bridge {

const char* reason_text(SafetyReason reason) {
  switch (reason) {
    case SafetyReason::kNonFiniteEstimate: return "non-finite state estimate";
    case SafetyReason::kRoll: return "roll beyond limit";
    case SafetyReason::kPitch: return "pitch beyond limit";
    case SafetyReason::kDeltaULimit: return "delta_u beyond per-axis limit";
    case SafetyReason::kDeltaURate: return "delta_u changing too fast";
  }
  return "unknown";
}

namespace {

template <size_t N>
double squared_norm(const std::array<double, N>& values) {
  double sum = 0.0;
  for (double value : values) sum += value * value;
  return sum;
}

}  // namespace

std::optional<SafetyReason> check_state(const SafetyConfig& config, const Estimate& estimate) {
  // The fields robot_sim/safety.py checks; any NaN or infinity makes the sum non-finite.
  const double sum = squared_norm(estimate.p) + squared_norm(estimate.vWorld) + squared_norm(estimate.rpy) +
                     squared_norm(estimate.omegaBody) + squared_norm(estimate.quat);
  if (!std::isfinite(sum)) return SafetyReason::kNonFiniteEstimate;
  if (std::fabs(estimate.rpy[0]) > config.max_roll_rad) return SafetyReason::kRoll;
  if (std::fabs(estimate.rpy[1]) > config.max_pitch_rad) return SafetyReason::kPitch;
  return std::nullopt;
}

std::optional<SafetyReason> check_command(const SafetyConfig& config, const Command& delta_u,
                                          const Command& previous_delta_u) {
  for (int i = 0; i < kCommandSize; ++i) {
    if (!(std::fabs(delta_u[i]) <= config.max_delta_u[i])) return SafetyReason::kDeltaULimit;  // NaN fails too
  }
  for (int i = 0; i < kCommandSize; ++i) {
    const double value = delta_u[i], last = previous_delta_u[i];
    const bool towards_zero = value * last >= 0.0 && std::fabs(value) <= std::fabs(last);
    if (std::fabs(value - last) > config.max_delta_u_step[i] && !towards_zero) return SafetyReason::kDeltaURate;
  }
  return std::nullopt;
}

SafetyChecker::SafetyChecker(SafetyConfig config) : config_(config) { reset(); }

void SafetyChecker::reset() {
  fallback_ = false;
  reason_.reset();
  last_failure_s_ = -INFINITY;
  previous_delta_u_ = Command{};
  failures_ = 0;
}

Command SafetyChecker::check(double time_s, const Estimate* estimate, const Command& delta_u) {
  if (!config_.enabled) return delta_u;
  std::optional<SafetyReason> reason = estimate ? check_state(config_, *estimate) : std::nullopt;
  if (!reason && !fallback_) reason = check_command(config_, delta_u, previous_delta_u_);
  if (reason) {
    failures_ += fallback_ ? 0 : 1;
    fallback_ = true;
    reason_ = reason;
    last_failure_s_ = time_s;
  } else if (fallback_ && time_s - last_failure_s_ >= config_.hold_s) {
    const std::optional<SafetyReason> leaving = check_command(config_, delta_u, previous_delta_u_);
    if (!leaving) {  // the tick that leaves fallback plays du
      fallback_ = false;
      reason_.reset();
    } else {
      reason_ = leaving;
      last_failure_s_ = time_s;
    }
  }
  const Command played = fallback_ ? Command{} : delta_u;
  previous_delta_u_ = played;
  return played;
}

SafeMux::SafeMux(CommandMuxConfig mux_config, SafetyConfig safety_config)
    : mux_(mux_config), checker_(safety_config) {}

std::optional<TapeOutcome> SafeMux::offer(const CommandTape& tape, int64_t now_us) {
  if (checker_.fallback()) return std::nullopt;
  return mux_.offer(tape, now_us);
}

MuxOutput SafeMux::command(const Command& command_operator, int64_t now_us, const Estimate* estimate) {
  const MuxOutput playback = mux_.command(command_operator, now_us);
  const double time_s = static_cast<double>(now_us) / static_cast<double>(kMicrosecondsPerSecond);
  const Command delta = checker_.check(time_s, estimate, playback.delta_u);
  if (!checker_.fallback()) return playback;
  mux_.reset();
  MuxOutput out;
  out.command_total = add(command_operator, delta);
  out.delta_u = delta;
  out.tape_expired = playback.tape_expired;
  out.tape_rejected = playback.tape_rejected;
  return out;
}

}  // namespace cheetah_bridge
