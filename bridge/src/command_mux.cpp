#include "cheetah_bridge/command_mux.hpp"

#include <cmath>
#include <stdexcept>

namespace cheetah_bridge {

const char* outcome_name(TapeOutcome outcome) {
  switch (outcome) {
    case TapeOutcome::kAccepted: return "accepted";
    case TapeOutcome::kDuplicate: return "duplicate";
    case TapeOutcome::kStale: return "stale";
    case TapeOutcome::kFromFuture: return "from_future";
    case TapeOutcome::kNonFinite: return "non_finite";
    case TapeOutcome::kBeyondLimit: return "beyond_limit";
    case TapeOutcome::kTooManySteps: return "too_many_steps";
    case TapeOutcome::kBadStep: return "bad_step";
    case TapeOutcome::kBadShape: return "bad_shape";
  }
  return "unknown";
}

bool is_validation_failure(TapeOutcome outcome) {
  return outcome == TapeOutcome::kNonFinite || outcome == TapeOutcome::kBeyondLimit ||
         outcome == TapeOutcome::kTooManySteps || outcome == TapeOutcome::kBadStep ||
         outcome == TapeOutcome::kBadShape;
}

Command add(const Command& a, const Command& b) {
  Command sum{};
  for (int i = 0; i < kCommandSize; ++i) sum[i] = a[i] + b[i];
  return sum;
}

int64_t step_microseconds(double step_s) {
  // nearbyint rounds half to even in the default rounding mode, as Python's round() does.
  return static_cast<int64_t>(std::nearbyint(step_s * static_cast<double>(kMicrosecondsPerSecond)));
}

int64_t floor_divide(int64_t numerator, int64_t denominator) {
  int64_t quotient = numerator / denominator;
  if ((numerator % denominator != 0) && ((numerator < 0) != (denominator < 0))) --quotient;
  return quotient;
}

CommandMux::CommandMux(CommandMuxConfig config) : config_(config) {
  for (double limit : config_.max_delta_u) {
    if (limit < 0.0) throw std::invalid_argument("max_delta_u must be 3 non-negative limits");
  }
}

void CommandMux::reset() {
  tape_.reset();
  step_us_ = 0;
  expired_ = false;
  last_rejected_ = false;
}

TapeOutcome CommandMux::offer(const CommandTape& tape, int64_t now_us) {
  const TapeOutcome outcome = check(tape, now_us);
  ++outcomes_[outcome];
  if (is_validation_failure(outcome)) last_rejected_ = true;
  if (outcome == TapeOutcome::kAccepted) {
    tape_ = tape;
    step_us_ = step_microseconds(tape.step_s);
    expired_ = false;
    last_rejected_ = false;
  }
  return outcome;
}

TapeOutcome CommandMux::check(const CommandTape& tape, int64_t now_us) const {
  if (static_cast<int64_t>(tape.delta_u.size()) > config_.max_tape_steps) return TapeOutcome::kTooManySteps;
  const double step_s = tape.step_s;
  if (!std::isfinite(step_s) || !(0.0 < step_s && step_s <= config_.max_step_s)) return TapeOutcome::kBadStep;
  if (step_microseconds(step_s) < 1) return TapeOutcome::kBadStep;
  for (const Command& row : tape.delta_u) {
    for (double value : row) {
      if (!std::isfinite(value)) return TapeOutcome::kNonFinite;
    }
  }
  for (const Command& row : tape.delta_u) {
    for (int i = 0; i < kCommandSize; ++i) {
      if (std::fabs(row[i]) > config_.max_delta_u[i]) return TapeOutcome::kBeyondLimit;
    }
  }
  if (tape.answers_utime > now_us) return TapeOutcome::kFromFuture;
  if (tape_) {
    if (tape.answers_utime == tape_->answers_utime && tape.sequence == tape_->sequence) return TapeOutcome::kDuplicate;
    if (tape.answers_utime < tape_->answers_utime) return TapeOutcome::kStale;
  }
  return TapeOutcome::kAccepted;
}

MuxOutput CommandMux::command(const Command& command_operator, int64_t now_us) {
  MuxOutput out;
  if (tape_) {
    const int64_t step = floor_divide(now_us - tape_->answers_utime, step_us_);
    if (step >= static_cast<int64_t>(tape_->delta_u.size())) {
      tape_.reset();
      expired_ = true;
      ++expirations_;
    } else if (step >= 0) {
      out.delta_u = tape_->delta_u[static_cast<size_t>(step)];
      out.tape_sequence = tape_->sequence;
      out.tape_step = step;
    }
  }
  out.command_total = add(command_operator, out.delta_u);
  out.tape_playing = out.tape_step != kNoTape;
  out.tape_expired = expired_;
  out.tape_rejected = last_rejected_;
  return out;
}

}  // namespace cheetah_bridge
