#include "cheetah_bridge/robot_bridge.hpp"

#include <lcm/lcm-cpp.hpp>

#include <cmath>
#include <stdexcept>
#include <string>
#include <sys/select.h>

namespace cheetah_bridge {

namespace {

using cheetah_lcm::robot_state_t;

const char kAdapterState[] = "adapter_state";
const char kAdapterTape[] = "adapter_tape";
const char kOperatorCommand[] = "operator_command";

template <size_t N>
void copy_to(double (&target)[N], const std::array<double, N>& source) {
  for (size_t i = 0; i < N; ++i) target[i] = source[i];
}

}  // namespace

int8_t wire_status(ControllerStatus controller, bool estop, bool fallback, bool operator_timeout) {
  if (controller == ControllerStatus::kFallen) return robot_state_t::STATUS_FALLEN;
  if (estop) return robot_state_t::STATUS_ESTOP;
  if (operator_timeout) return robot_state_t::STATUS_OPERATOR_TIMEOUT;
  if (fallback) return robot_state_t::STATUS_SAFETY_FALLBACK;
  return controller == ControllerStatus::kStandingUp ? robot_state_t::STATUS_STANDING_UP : robot_state_t::STATUS_OK;
}

int32_t state_flags(const MuxOutput& playback, bool resent, bool overrun) {
  int32_t flags = 0;
  flags |= playback.tape_playing ? robot_state_t::FLAG_TAPE_PLAYING : 0;
  flags |= playback.tape_expired ? robot_state_t::FLAG_TAPE_EXPIRED : 0;
  flags |= playback.tape_rejected ? robot_state_t::FLAG_TAPE_REJECTED : 0;
  flags |= resent ? robot_state_t::FLAG_RESENT : 0;
  flags |= overrun ? robot_state_t::FLAG_DEADLINE_OVERRUN : 0;
  return flags;
}

namespace {

// The watchdog runs for an operator on LCM in real time only, as the simulator's robot loop runs it.
OperatorWatchdogConfig watchdog_config(const BridgeConfig& config) {
  OperatorWatchdogConfig watchdog;
  watchdog.enabled = config.operator_source == OperatorSource::kLcm &&
                     config.clock_mode == robot_state_t::CLOCK_REAL_TIME;
  watchdog.timeout_s = config.safety.operator_timeout_s;
  watchdog.deceleration = config.safety.operator_stop_deceleration;
  return watchdog;
}

}  // namespace

BridgeCore::BridgeCore(const BridgeConfig& config)
    : config_(config), safe_mux_(config.mux, config.safety), watchdog_(watchdog_config(config)) {}

std::string BridgeCore::receive_tape(const void* data, size_t size) {
  const Decoded<CommandTape> decoded = decode_tape(data, size);
  if (!decoded.value) {
    record_bad(kAdapterTape, decoded.bad_kind);
    return "bad_" + decoded.bad_kind;
  }
  const CommandTape& tape = *decoded.value;
  if (tape.answers_sequence > latest_answer_) latest_answer_ = tape.answers_sequence;
  if (estop_) return "ignored_estop";
  if (watchdog_.tripped()) return "ignored_operator_timeout";
  const std::optional<TapeOutcome> outcome = safe_mux_.offer(tape, now_us_);
  if (!outcome) return "ignored_fallback";
  if (is_validation_failure(*outcome) || *outcome == TapeOutcome::kFromFuture || *outcome == TapeOutcome::kStale) {
    record_bad(kAdapterTape, std::string("rejected_") + outcome_name(*outcome));
  }
  return outcome_name(*outcome);
}

std::string BridgeCore::receive_operator(const void* data, size_t size) {
  const Decoded<OperatorCommand> decoded = decode_operator(data, size);
  if (!decoded.value) {
    record_bad(kOperatorCommand, decoded.bad_kind);
    return "bad_" + decoded.bad_kind;
  }
  operator_ = decoded.value;
  if (operator_->estop()) estop_ = true;
  watchdog_.heard(now_us_);
  return "ok";
}

Command BridgeCore::operator_command(const TickInput& input) const {
  if (estop_) return Command{};
  if (config_.operator_source == OperatorSource::kTickInput) return input.command_operator;
  return operator_ ? operator_->command : Command{};
}

TickOutput BridgeCore::tick(const TickInput& input, robot_state_t* message) {
  if (sequence_ > 0 && input.utime <= now_us_) {
    throw std::invalid_argument("robot clock went from " + std::to_string(now_us_) + " us to " +
                                std::to_string(input.utime) + " us: utime must increase every tick (tapes are "
                                "timed on it); restart the bridge when the robot clock restarts");
  }
  for (double value : input.command_operator) {
    if (config_.operator_source == OperatorSource::kTickInput && !std::isfinite(value)) {
      throw std::invalid_argument("operator command must be 3 finite numbers [yaw rate rad/s, v_x m/s, v_y m/s]");
    }
  }
  if (input.estop) estop_ = true;
  now_us_ = input.utime;
  const Command command_operator = watchdog_.command(operator_command(input), now_us_);
  if (watchdog_.tripped()) safe_mux_.drop_tape();  // tapes are ignored while the operator is silent
  TickOutput out;
  out.playback = safe_mux_.command(command_operator, now_us_, &input.estimate);
  out.command = estop_ ? add(Command{}, command_operator) : add(command_operator, out.playback.delta_u);
  out.operator_timeout = watchdog_.tripped();
  out.command_operator = command_operator;
  out.status = wire_status(input.status, estop_, safe_mux_.fallback(), out.operator_timeout);
  out.flags = state_flags(out.playback, false, input.deadline_overrun);
  out.estop = estop_;
  out.sequence = sequence_++;

  message->utime = input.utime;
  message->sequence = out.sequence;
  const Estimate& estimate = input.estimate;
  copy_to(message->p, estimate.p);
  copy_to(message->vWorld, estimate.vWorld);
  copy_to(message->vBody, estimate.vBody);
  copy_to(message->rpy, estimate.rpy);
  copy_to(message->omegaBody, estimate.omegaBody);
  copy_to(message->omegaWorld, estimate.omegaWorld);
  copy_to(message->quat, estimate.quat);
  copy_to(message->contact_phase, input.contact_phase);
  copy_to(message->stance_progress, input.stance_progress);
  copy_to(message->command_operator, command_operator);
  copy_to(message->command_total, out.command);
  message->tape_sequence = out.playback.tape_sequence;
  message->tape_step = static_cast<int32_t>(out.playback.tape_step);
  message->status = out.status;
  message->clock_mode = config_.clock_mode;
  message->flags = out.flags;
  return out;
}

RobotBridge::RobotBridge(const BridgeConfig& config)
    : config_(config), lcm_(new lcm::LCM(config.lcm_url)), core_(config) {
  if (!lcm_->good()) {
    throw std::runtime_error("LCM could not start on " + config.lcm_url +
                             ": check the URL and that multicast reaches this host (python -m common.lcm_url)");
  }
  lcm_->subscribe(kAdapterTape, &RobotBridge::on_tape, this);
  lcm_->subscribe(kOperatorCommand, &RobotBridge::on_operator, this);
}

RobotBridge::~RobotBridge() = default;

void RobotBridge::on_tape(const lcm::ReceiveBuffer* buffer, const std::string&) {
  core_.receive_tape(buffer->data, buffer->data_size);
}

void RobotBridge::on_operator(const lcm::ReceiveBuffer* buffer, const std::string&) {
  core_.receive_operator(buffer->data, buffer->data_size);
}

int RobotBridge::receive(int timeout_ms) {
  int handled = 0;
  int wait_ms = timeout_ms < 0 ? 0 : timeout_ms;
  const int fd = lcm_->getFileno();
  while (true) {
    fd_set readable;
    FD_ZERO(&readable);
    FD_SET(fd, &readable);
    timeval timeout{wait_ms / 1000, (wait_ms % 1000) * 1000};
    if (select(fd + 1, &readable, nullptr, nullptr, &timeout) <= 0) break;
    if (lcm_->handleTimeout(0) <= 0) break;
    ++handled;
    wait_ms = 0;
  }
  return handled;
}

TickOutput RobotBridge::tick(const TickInput& input) {
  if (config_.receive_every_tick) receive(0);
  const TickOutput out = core_.tick(input, &last_state_);
  have_state_ = true;
  publish(last_state_);
  return out;
}

void RobotBridge::resend_last_state() {
  if (!have_state_) return;
  robot_state_t resent = last_state_;
  resent.flags |= robot_state_t::FLAG_RESENT;
  publish(resent);
}

void RobotBridge::publish(const robot_state_t& message) {
  lcm_->publish(kAdapterState, &message);
  ++published_;
}

}  // namespace cheetah_bridge
