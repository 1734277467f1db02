// Unit tests of the operator watchdog (ctest): the ramp, arming, tripping and resuming, and the
// bridge running it for an operator on LCM in real time only. tests/test_bridge.py compares the
// same logic with robot_sim/operator_watchdog.py event for event.
#include <cmath>
#include <functional>
#include <stdexcept>
#include <vector>

#include "check.hpp"
#include "cheetah_bridge/robot_bridge.hpp"
#include "cheetah_lcm/command_tape_t.hpp"
#include "cheetah_lcm/velocity_command_t.hpp"

using namespace cheetah_bridge;
using cheetah_lcm::robot_state_t;

namespace {

constexpr int64_t kTickUs = 2000;
constexpr int64_t kTimeoutUs = 500000;  // SafetyConfig's default operator_timeout_s

bool throws_invalid_argument(const std::function<void()>& call) {
  try {
    call();
  } catch (const std::invalid_argument&) {
    return true;
  }
  return false;
}

template <typename Message>
std::vector<uint8_t> bytes_of(const Message& message) {
  std::vector<uint8_t> bytes(static_cast<size_t>(message.getEncodedSize()));
  message.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  return bytes;
}

std::vector<uint8_t> operator_bytes(const Command& command) {
  cheetah_lcm::velocity_command_t message{};
  for (int i = 0; i < kCommandSize; ++i) message.command[i] = command[i];
  return bytes_of(message);
}

std::vector<uint8_t> tape_bytes(int64_t answers_utime) {
  cheetah_lcm::command_tape_t message{};
  message.answers_sequence = answers_utime / kTickUs;
  message.answers_utime = answers_utime;
  message.step_s = 0.05;  // 20 steps: 1 s
  message.num_steps = 20;
  message.delta_u.assign(20, {0.0, 0.1, 0.0});
  return bytes_of(message);
}

void test_ramp_to_zero() {
  const Command start{0.4, 1.0, -0.3};
  const Command rate{4.0, 2.0, 2.0};
  CHECK(ramp_to_zero(start, rate, 0.0) == start);
  const Command later = ramp_to_zero(start, rate, 0.05);
  CHECK(later[0] == 0.4 - 4.0 * 0.05 && later[1] == 1.0 - 2.0 * 0.05 && later[2] == -(0.3 - 2.0 * 0.05));
  const Command stopped = ramp_to_zero(start, rate, 0.5);  // v_x reaches zero at 0.5 s, the others before
  CHECK(stopped[0] == 0.0 && stopped[1] == 0.0 && stopped[2] == 0.0 && std::signbit(stopped[2]));
  CHECK(ramp_to_zero(start, rate, 10.0)[1] == 0.0);  // stays at zero
}

void test_trips_after_the_timeout_and_resumes() {
  OperatorWatchdog watchdog;
  const Command walking{0.2, 1.0, 0.0};
  CHECK(watchdog.command(walking, 10 * kTimeoutUs) == walking && !watchdog.armed());  // not armed: no trip
  watchdog.heard(1000000);
  CHECK(watchdog.armed() && watchdog.command(walking, 1000000 + kTimeoutUs) == walking && !watchdog.tripped());
  const int64_t trip_us = 1000000 + kTimeoutUs + kTickUs;
  const Command last{9.0, 9.0, 9.0};
  CHECK(watchdog.command(last, trip_us) == last);  // the ramp starts here, from the command of this tick
  CHECK(watchdog.tripped() && watchdog.trips() == 1);
  const Command ramped = watchdog.command(Command{}, trip_us + 100000);  // what it runs no longer matters
  CHECK(ramped[1] == 9.0 - 2.0 * 0.1 && ramped[0] == 9.0 - 4.0 * 0.1);
  watchdog.heard(trip_us + 200000);  // a fresh command clears it at once
  CHECK(!watchdog.tripped() && watchdog.command(walking, trip_us + 202000) == walking);
  CHECK(watchdog.command(walking, trip_us + 200000 + kTimeoutUs + kTickUs)[1] == 1.0 && watchdog.trips() == 2);
}

void test_off_and_bad_configs() {
  OperatorWatchdogConfig off;
  off.timeout_s = 0.0;
  OperatorWatchdog never(off);
  never.heard(0);
  CHECK(never.command(Command{0.0, 1.0, 0.0}, 100 * kTimeoutUs)[1] == 1.0 && !never.tripped());
  OperatorWatchdogConfig negative;
  negative.timeout_s = -0.1;
  CHECK(throws_invalid_argument([&] { OperatorWatchdog bad(negative); }));
  OperatorWatchdogConfig stuck;
  stuck.deceleration = {4.0, 0.0, 2.0};
  CHECK(throws_invalid_argument([&] { OperatorWatchdog bad(stuck); }));
}

// Ticks the core from utime from_us to to_us (exclusive); the last output and message.
TickOutput run(BridgeCore& core, int64_t from_us, int64_t to_us, robot_state_t* message) {
  TickInput input;
  TickOutput out;
  for (int64_t utime = from_us; utime < to_us; utime += kTickUs) {
    input.utime = utime;
    out = core.tick(input, message);
  }
  return out;
}

void test_bridge_on_lcm_in_real_time() {
  BridgeConfig config;
  config.operator_source = OperatorSource::kLcm;
  BridgeCore core(config);
  robot_state_t message;
  const std::vector<uint8_t> walk = operator_bytes({0.0, 1.0, 0.0});
  CHECK(core.receive_operator(walk.data(), walk.size()) == "ok");
  TickOutput out = run(core, 0, 100000, &message);
  CHECK(core.receive_operator(walk.data(), walk.size()) == "ok");  // heard at the latest tick's clock, 98 ms
  const std::vector<uint8_t> tape = tape_bytes(98000);
  CHECK(core.receive_tape(tape.data(), tape.size()) == "accepted");
  out = run(core, 100000, 98000 + kTimeoutUs + kTickUs, &message);  // silent, but not beyond the timeout
  CHECK(out.status == robot_state_t::STATUS_OK && out.command[1] == 1.0 + 0.1 && out.playback.tape_playing);
  out = run(core, 98000 + kTimeoutUs + kTickUs, 98000 + kTimeoutUs + 3 * kTickUs, &message);  // trips, then 2 ms
  CHECK(out.operator_timeout && message.status == robot_state_t::STATUS_OPERATOR_TIMEOUT);
  CHECK(!out.playback.tape_playing && message.tape_sequence == robot_state_t::NO_TAPE);  // the tape is dropped
  CHECK(message.command_total[1] == 1.0 - 2.0 * 0.002 && message.command_operator[1] == message.command_total[1]);
  CHECK(core.receive_tape(tape.data(), tape.size()) == "ignored_operator_timeout");
  out = run(core, 98000 + kTimeoutUs + 3 * kTickUs, 2000000, &message);
  CHECK(out.command == Command{} && out.status == robot_state_t::STATUS_OPERATOR_TIMEOUT);
  const std::vector<uint8_t> turn = operator_bytes({0.3, 0.0, 0.0});
  CHECK(core.receive_operator(turn.data(), turn.size()) == "ok");
  out = run(core, 2000000, 2000000 + kTickUs, &message);
  CHECK(out.status == robot_state_t::STATUS_OK && out.command[0] == 0.3 && core.watchdog().trips() == 1);
}

void test_bridge_never_trips_in_lockstep_or_on_the_controllers_command() {
  for (const bool lockstep : {true, false}) {
    BridgeConfig config;
    config.operator_source = lockstep ? OperatorSource::kLcm : OperatorSource::kTickInput;
    config.clock_mode = lockstep ? robot_state_t::CLOCK_LOCKSTEP : robot_state_t::CLOCK_REAL_TIME;
    BridgeCore core(config);
    robot_state_t message;
    const std::vector<uint8_t> walk = operator_bytes({0.0, 1.0, 0.0});
    core.receive_operator(walk.data(), walk.size());
    TickInput input;
    input.command_operator = {0.0, 0.7, 0.0};
    TickOutput out;
    for (int64_t utime = 0; utime < 4 * kTimeoutUs; utime += kTickUs) {
      input.utime = utime;
      out = core.tick(input, &message);
    }
    CHECK(!out.operator_timeout && out.status == robot_state_t::STATUS_OK);
    CHECK(out.command[1] == (lockstep ? 1.0 : 0.7));  // kLcm runs the LCM command, kTickInput the controller's
  }
}

}  // namespace

int main() {
  return cheetah_bridge_test::run_tests({
      {"ramp to zero", test_ramp_to_zero},
      {"trips after the timeout and resumes", test_trips_after_the_timeout_and_resumes},
      {"off and bad configs", test_off_and_bad_configs},
      {"bridge on LCM in real time", test_bridge_on_lcm_in_real_time},
      {"never trips in lockstep or on the controller's command",
       test_bridge_never_trips_in_lockstep_or_on_the_controllers_command},
  });
}
