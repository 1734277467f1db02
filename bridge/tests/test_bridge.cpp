// Unit tests of the bridge (ctest): mux timing and validation, safety fallback, wire decoding,
// e-stop and the published state. tests/test_bridge.py compares the same code with robot_sim's.
#include <cmath>
#include <functional>
#include <iostream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "check.hpp"
#include "cheetah_bridge/robot_bridge.hpp"
#include "cheetah_lcm/command_tape_t.hpp"
#include "cheetah_lcm/velocity_command_t.hpp"

using namespace cheetah_bridge;

namespace {

const Command kOperator{0.1, 0.5, 0.0};
constexpr int64_t kStepUs = 20000;

CommandTape tape(int64_t sequence, int64_t answers_utime, std::vector<Command> steps, double step_s = 0.02) {
  CommandTape t;
  t.sequence = sequence;
  t.answers_sequence = answers_utime / 2000;
  t.answers_utime = answers_utime;
  t.step_s = step_s;
  t.delta_u = std::move(steps);
  return t;
}

std::vector<uint8_t> encode_tape(const CommandTape& t) {
  cheetah_lcm::command_tape_t message;
  message.sequence = t.sequence;
  message.answers_sequence = t.answers_sequence;
  message.answers_utime = t.answers_utime;
  message.step_s = t.step_s;
  message.policy = 1;
  message.num_steps = static_cast<int32_t>(t.delta_u.size());
  for (const Command& row : t.delta_u) message.delta_u.push_back({row[0], row[1], row[2]});
  std::vector<uint8_t> bytes(static_cast<size_t>(message.getEncodedSize()));
  message.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  return bytes;
}

void test_step_timing_and_expiry() {
  CommandMux mux;
  CHECK(mux.offer(tape(1, 100000, {{0.0, 0.1, 0.0}, {0.0, 0.2, 0.0}}), 100000) == TapeOutcome::kAccepted);
  MuxOutput out = mux.command(kOperator, 98000);  // before step 0: nothing, not expired
  CHECK(!out.tape_playing && !out.tape_expired && out.delta_u[1] == 0.0);
  out = mux.command(kOperator, 100000 + kStepUs - 1);
  CHECK(out.tape_playing && out.tape_step == 0 && out.command_total[1] == 0.5 + 0.1);
  out = mux.command(kOperator, 100000 + kStepUs);
  CHECK(out.tape_step == 1 && out.tape_sequence == 1 && out.delta_u[1] == 0.2);
  out = mux.command(kOperator, 100000 + 2 * kStepUs);
  CHECK(!out.tape_playing && out.tape_expired && out.tape_step == kNoTape && out.command_total == add(kOperator, {}));
  CHECK(mux.expirations() == 1 && !mux.current_tape());
}

void test_validation_outcomes() {
  CommandMux mux;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK(mux.offer(tape(1, 0, std::vector<Command>(201)), 0) == TapeOutcome::kTooManySteps);
  CHECK(mux.offer(tape(1, 0, {{}}, 0.0), 0) == TapeOutcome::kBadStep);
  CHECK(mux.offer(tape(1, 0, {{}}, 1.5), 0) == TapeOutcome::kBadStep);
  CHECK(mux.offer(tape(1, 0, {{}}, 4e-7), 0) == TapeOutcome::kBadStep);  // rounds to 0 us
  CHECK(mux.offer(tape(1, 0, {{}}, nan), 0) == TapeOutcome::kBadStep);
  CHECK(mux.offer(tape(1, 0, {{0.0, nan, 0.0}}), 0) == TapeOutcome::kNonFinite);
  CHECK(mux.offer(tape(1, 0, {{0.0, 0.61, 0.0}}), 0) == TapeOutcome::kBeyondLimit);
  CHECK(mux.command(kOperator, 0).tape_rejected);
  CHECK(mux.offer(tape(1, 2000, {{}}), 0) == TapeOutcome::kFromFuture);
  CHECK(mux.offer(tape(2, 20000, {{}}), 20000) == TapeOutcome::kAccepted);
  CHECK(!mux.command(kOperator, 20000).tape_rejected);  // cleared by an accepted tape
  CHECK(mux.offer(tape(2, 20000, {{}}), 20000) == TapeOutcome::kDuplicate);
  CHECK(mux.offer(tape(3, 0, {{}}), 20000) == TapeOutcome::kStale);
  CHECK(mux.offer(tape(4, 20000, {{0.0, 0.3, 0.0}}), 20000) == TapeOutcome::kAccepted);  // same state, new tape
  CHECK(mux.outcomes().at(TapeOutcome::kBadStep) == 4);
}

void test_python_arithmetic() {
  CHECK(floor_divide(-1, kStepUs) == -1 && floor_divide(kStepUs, kStepUs) == 1 && floor_divide(0, 7) == 0);
  CHECK(step_microseconds(0.02) == 20000);
  CHECK(step_microseconds(2.5e-6) == 2 || std::fabs(2.5e-6 * 1e6 - 2.5) > 0.0);  // ties to even when exact
  CHECK(std::nearbyint(2.5) == 2.0 && std::nearbyint(3.5) == 4.0);
}

void test_safety_fallback_and_recovery() {
  SafeMux safe(CommandMuxConfig{}, SafetyConfig{});
  Estimate level;
  CHECK(safe.offer(tape(1, 0, std::vector<Command>(100, Command{0.0, 0.1, 0.0})), 0) == TapeOutcome::kAccepted);
  CHECK(safe.command(kOperator, 0, &level).tape_playing);
  Estimate rolled = level;
  rolled.rpy[0] = 0.6;
  MuxOutput out = safe.command(kOperator, 2000, &rolled);
  CHECK(safe.fallback() && !out.tape_playing && out.delta_u == Command{} && out.tape_sequence == kNoTape);
  CHECK(safe.checker().reason() == SafetyReason::kRoll && safe.checker().failures() == 1);
  CHECK(!safe.offer(tape(2, 2000, {{}}), 2000));  // ignored in fallback
  safe.command(kOperator, 2000 + 999998, &level);
  CHECK(safe.fallback());  // hold_s not yet over
  safe.command(kOperator, 2000 + 1000000, &level);
  CHECK(!safe.fallback());
  Estimate broken = level;
  broken.vWorld[2] = std::numeric_limits<double>::infinity();
  safe.command(kOperator, 2000 + 1002000, &broken);
  CHECK(safe.checker().reason() == SafetyReason::kNonFiniteEstimate);
}

void test_rate_limit_away_from_zero() {
  SafetyConfig config;
  CHECK(check_command(config, {0.0, 0.3, 0.0}, {}) == SafetyReason::kDeltaURate);
  CHECK(!check_command(config, {0.0, 0.0, 0.0}, {0.0, 0.5, 0.0}));  // towards zero is always allowed
  CHECK(check_command(config, {0.0, 0.61, 0.0}, {0.0, 0.6, 0.0}) == SafetyReason::kDeltaULimit);
}

void test_wire_decoding() {
  const std::vector<uint8_t> good = encode_tape(tape(5, 0, {{0.0, 0.1, 0.0}}));
  CHECK(decode_tape(good.data(), good.size()).value->delta_u.at(0)[1] == 0.1);
  CHECK(decode_tape(good.data(), 5).bad_kind == "too_short");
  CHECK(decode_tape(good.data(), good.size() - 1).bad_kind == "truncated");
  std::vector<uint8_t> longer = good;
  longer.push_back(0);
  CHECK(decode_tape(longer.data(), longer.size()).bad_kind == "trailing_bytes");
  std::vector<uint8_t> huge = good;  // num_steps (bytes 49-52) = 0x7fffffff: no allocation, truncated
  huge[49] = 0x7f, huge[50] = huge[51] = huge[52] = 0xff;
  CHECK(decode_tape(huge.data(), huge.size()).bad_kind == "truncated");
  std::vector<uint8_t> negative(good.begin(), good.begin() + 53);
  negative[49] = negative[50] = negative[51] = negative[52] = 0xff;
  CHECK(decode_tape(negative.data(), negative.size()).bad_kind == "bad_length");
  std::vector<uint8_t> unknown = good;
  unknown[0] ^= 0xff;
  CHECK(decode_tape(unknown.data(), unknown.size()).bad_kind == "unknown_type");
  cheetah_lcm::velocity_command_t command{};
  std::vector<uint8_t> other(static_cast<size_t>(command.getEncodedSize()));
  command.encode(other.data(), 0, static_cast<int>(other.size()));
  CHECK(decode_tape(other.data(), other.size()).bad_kind == "wrong_type");
  CHECK(decode_operator(other.data(), other.size()).value.has_value());
  const std::vector<uint8_t> infinite = encode_tape(tape(5, 0, {{0.0, INFINITY, 0.0}}));
  CHECK(decode_tape(infinite.data(), infinite.size()).bad_kind == "non_finite");
}

void test_core_estop_and_published_state() {
  BridgeCore core{BridgeConfig{}};
  cheetah_lcm::robot_state_t message;
  TickInput input;
  input.command_operator = kOperator;
  input.contact_phase = {0.1, 0.6, 0.6, 0.1};
  TickOutput out = core.tick(input, &message);
  CHECK(out.sequence == 0 && message.status == cheetah_lcm::robot_state_t::STATUS_OK);
  const std::vector<uint8_t> bytes = encode_tape(tape(1, 0, std::vector<Command>(10, Command{0.0, 0.1, 0.0})));
  CHECK(core.receive_tape(bytes.data(), bytes.size()) == "accepted" && core.latest_answer() == 0);
  input.utime = 2000;
  out = core.tick(input, &message);
  CHECK(out.command[1] == 0.5 + 0.1 && message.command_total[1] == out.command[1] && message.tape_sequence == 1);
  CHECK(message.contact_phase[1] == 0.6 && (message.flags & cheetah_lcm::robot_state_t::FLAG_TAPE_PLAYING));
  cheetah_lcm::velocity_command_t stop{};
  stop.flags = cheetah_lcm::velocity_command_t::FLAG_ESTOP;
  std::vector<uint8_t> stop_bytes(static_cast<size_t>(stop.getEncodedSize()));
  stop.encode(stop_bytes.data(), 0, static_cast<int>(stop_bytes.size()));
  CHECK(core.receive_operator(stop_bytes.data(), stop_bytes.size()) == "ok" && core.estopped());
  CHECK(core.receive_tape(bytes.data(), bytes.size()) == "ignored_estop");
  input.utime = 4000;
  out = core.tick(input, &message);
  CHECK(out.estop && out.command == Command{} && message.status == cheetah_lcm::robot_state_t::STATUS_ESTOP);
  CHECK(message.command_operator[1] == 0.0);
  input.status = ControllerStatus::kFallen;
  input.utime = 6000;
  CHECK(core.tick(input, &message).status == cheetah_lcm::robot_state_t::STATUS_FALLEN);
  CHECK(core.bad_input().empty());
}

bool throws_invalid_argument(const std::function<void()>& call) {
  try {
    call();
  } catch (const std::invalid_argument&) {
    return true;
  }
  return false;
}

void test_core_refuses_bad_ticks() {
  BridgeCore core{BridgeConfig{}};
  cheetah_lcm::robot_state_t message;
  TickInput input;
  input.utime = 2000;
  core.tick(input, &message);
  CHECK(throws_invalid_argument([&] { core.tick(input, &message); }));  // the clock did not move
  input.utime = 4000;
  input.command_operator[1] = std::numeric_limits<double>::quiet_NaN();
  CHECK(throws_invalid_argument([&] { core.tick(input, &message); }));
  input.command_operator[1] = 0.5;
  CHECK(core.tick(input, &message).sequence == 1);
  input.utime = 6000;
  input.estop = true;  // the controller's own e-stop latches like FLAG_ESTOP
  CHECK(core.tick(input, &message).estop);
  input.utime = 8000;
  input.estop = false;
  const TickOutput out = core.tick(input, &message);
  CHECK(out.estop && out.command == Command{} && out.status == cheetah_lcm::robot_state_t::STATUS_ESTOP);
}

}  // namespace

int main() {
  const std::vector<std::pair<const char*, std::function<void()>>> tests = {
      {"step timing and expiry", test_step_timing_and_expiry},
      {"validation outcomes", test_validation_outcomes},
      {"python arithmetic", test_python_arithmetic},
      {"safety fallback and recovery", test_safety_fallback_and_recovery},
      {"rate limit away from zero", test_rate_limit_away_from_zero},
      {"wire decoding", test_wire_decoding},
      {"core e-stop and published state", test_core_estop_and_published_state},
      {"core refuses bad ticks", test_core_refuses_bad_ticks},
  };
  return cheetah_bridge_test::run_tests(tests);
}
