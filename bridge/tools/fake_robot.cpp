// A fake robot: replays recorded estimator states through RobotBridge over LCM, as a
// Cheetah-Software controller would call it, in lockstep with the adapter.
//
//   fake_robot --lcm-url URL --replay FILE [--mode lockstep|realtime] [--operator replay|lcm]
//              [--ticks-per-answer 10] [--timeout-ms 100] [--resends 3] [--startup-wait-s 30]
//              [--max-consecutive-misses 3]
//
// FILE holds "tick" lines (tools/replay_format.hpp): the clock, estimate, contact phases and
// operator command of each control tick, e.g. taken from a simulator run. The bridge computes the
// executed command from the adapter's live tapes. Lockstep as robot_sim/robot_loop.py: at every
// ticks-per-answer-th tick the replay waits for the tape answering that state, resends the state
// (flagged RESENT) after each timeout, and counts a miss after the resends; after
// max-consecutive-misses misses it stops waiting until a tape arrives again. In realtime mode it
// runs as on hardware instead: one tick per control period on steady-clock deadlines (the period
// is the replay's utime step), the bridge handling received messages at the start of each tick,
// a late tick flagged as a deadline overrun on the next, at most 10 ticks of catch-up, and no
// waiting for the adapter. --operator lcm takes u from operator_command on the wire instead of the
// replay (OperatorSource::kLcm), with the operator watchdog in realtime mode: the dry run of a robot
// driven by teleop or a timeline. Ends with a line
// "fake robot summary json: {...}". Exit status 0 replayed, 2 bad arguments or file, 3 LCM error.
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <thread>

#include "replay_format.hpp"

using namespace cheetah_bridge;
using Clock = std::chrono::steady_clock;

namespace {

struct Options {
  std::string lcm_url;
  std::string replay;
  bool realtime = false;
  bool operator_from_lcm = false;
  int64_t ticks_per_answer = 10;
  int timeout_ms = 100;
  int resends = 3;
  double startup_wait_s = 30.0;
  int max_consecutive_misses = 3;
};

constexpr int64_t kMaxCatchUpTicks = 10;

struct Counts {
  int64_t ticks = 0, lockstep_points = 0, answered = 0, misses = 0, resends = 0, consecutive_misses = 0;
  int64_t overruns = 0, dropped_ticks = 0;
  double max_abs_delta_u = 0.0;
};

std::vector<TickInput> read_replay(const std::string& path) {
  std::ifstream file(path);
  if (!file) throw std::runtime_error("cannot open replay file " + path);
  std::vector<TickInput> ticks;
  for_each_event(file, [&](const std::string& kind, Tokens& tokens, int line_number) {
    if (kind != "tick") throw std::runtime_error(path + " line " + std::to_string(line_number) + ": expected tick");
    ticks.push_back(parse_tick(tokens));
  });
  if (ticks.empty()) throw std::runtime_error(path + " holds no tick lines");
  return ticks;
}

class Replay {
 public:
  Replay(const Options& options, RobotBridge& bridge) : options_(options), bridge_(bridge) {}

  void run(const std::vector<TickInput>& ticks) {
    if (options_.realtime) {
      run_realtime(ticks);
      return;
    }
    for (size_t tick = 0; tick < ticks.size(); ++tick) {
      const TickOutput out = bridge_.tick(ticks[tick]);
      note(out);
      if (static_cast<int64_t>(tick) % options_.ticks_per_answer == 0) lockstep_wait(out.sequence, tick == 0);
    }
  }

  const Counts& counts() const { return counts_; }

 private:
  void note(const TickOutput& out) {
    ++counts_.ticks;
    for (double value : out.playback.delta_u) counts_.max_abs_delta_u = std::max(counts_.max_abs_delta_u, std::fabs(value));
  }

  // Deadlines one control period apart on the steady clock; late ticks flag the next one.
  void run_realtime(std::vector<TickInput> ticks) {
    const int64_t period_us = ticks.size() > 1 ? ticks[1].utime - ticks[0].utime : 2000;
    if (period_us <= 0) throw std::runtime_error("the replay's utime must increase");
    const auto period = std::chrono::microseconds(period_us);
    Clock::time_point deadline = Clock::now() + period;
    bool overran = false;
    for (TickInput& input : ticks) {
      input.deadline_overrun = overran;
      note(bridge_.tick(input));
      const Clock::time_point now = Clock::now();
      overran = now > deadline;
      counts_.overruns += overran ? 1 : 0;
      if (now - deadline > kMaxCatchUpTicks * period) {
        const int64_t dropped = (now - deadline) / period;
        counts_.dropped_ticks += dropped;
        deadline += dropped * period;
      }
      std::this_thread::sleep_until(deadline);
      deadline += period;
    }
  }

  void lockstep_wait(int64_t sequence, bool first) {
    ++counts_.lockstep_points;
    if (absent_ && bridge_.core().latest_answer() > answer_when_absent_) absent_ = false;
    if (absent_) {
      bridge_.receive(0);
      ++counts_.misses;
      return;
    }
    const int resends = first ? static_cast<int>(std::ceil(options_.startup_wait_s * 1000.0 / options_.timeout_ms))
                              : options_.resends;
    for (int attempt = 0; attempt <= resends; ++attempt) {
      if (wait_for_answer(sequence)) break;
      if (attempt < resends) {
        bridge_.resend_last_state();
        counts_.resends += first ? 0 : 1;
      }
    }
    score(sequence);
  }

  bool wait_for_answer(int64_t sequence) {
    const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(options_.timeout_ms);
    while (bridge_.core().latest_answer() < sequence) {
      const auto remaining = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      if (remaining <= 0) return bridge_.core().latest_answer() >= sequence;
      bridge_.receive(static_cast<int>(remaining));
    }
    return true;
  }

  void score(int64_t sequence) {
    if (bridge_.core().latest_answer() >= sequence) {
      ++counts_.answered;
      counts_.consecutive_misses = 0;
      return;
    }
    ++counts_.misses;
    if (++counts_.consecutive_misses >= options_.max_consecutive_misses) {
      absent_ = true;
      answer_when_absent_ = bridge_.core().latest_answer();
      std::cerr << "fake_robot: no adapter answer for " << counts_.consecutive_misses
                << " lockstep points: running on the operator command alone until a tape arrives\n";
    }
  }

  const Options& options_;
  RobotBridge& bridge_;
  Counts counts_;
  bool absent_ = false;
  int64_t answer_when_absent_ = -1;
};

Options parse(int argc, char** argv) {
  Options options;
  for (int i = 1; i < argc; ++i) {
    const std::string name = argv[i];
    if (i + 1 >= argc) throw std::invalid_argument(name + " needs a value");
    const std::string value = argv[++i];
    if (name == "--lcm-url") options.lcm_url = value;
    else if (name == "--replay") options.replay = value;
    else if (name == "--mode") {
      if (value != "lockstep" && value != "realtime") throw std::invalid_argument("--mode must be lockstep or realtime");
      options.realtime = value == "realtime";
    }
    else if (name == "--operator") {
      if (value != "replay" && value != "lcm") throw std::invalid_argument("--operator must be replay or lcm");
      options.operator_from_lcm = value == "lcm";
    }
    else if (name == "--ticks-per-answer") options.ticks_per_answer = std::stoll(value);
    else if (name == "--timeout-ms") options.timeout_ms = std::stoi(value);
    else if (name == "--resends") options.resends = std::stoi(value);
    else if (name == "--startup-wait-s") options.startup_wait_s = std::stod(value);
    else if (name == "--max-consecutive-misses") options.max_consecutive_misses = std::stoi(value);
    else throw std::invalid_argument("unknown option " + name);
  }
  if (options.lcm_url.empty() || options.replay.empty()) throw std::invalid_argument("--lcm-url and --replay are required");
  if (options.lcm_url.find("ttl=0") == std::string::npos && options.lcm_url.rfind("memq://", 0) != 0) {
    throw std::invalid_argument("the fake robot only runs on this host: give a udpm URL with ttl=0 (got " +
                                options.lcm_url + ")");
  }
  if (options.ticks_per_answer < 1 || options.timeout_ms < 1) throw std::invalid_argument("periods must be positive");
  return options;
}

void print_summary(const Counts& counts, const RobotBridge& bridge) {
  const auto& mux = bridge.core().safe_mux().mux();
  std::cout << "fake robot summary json: {\"ticks\": " << counts.ticks << ", \"lockstep_points\": "
            << counts.lockstep_points << ", \"answered\": " << counts.answered << ", \"misses\": " << counts.misses
            << ", \"resends\": " << counts.resends << ", \"overruns\": " << counts.overruns
            << ", \"dropped_ticks\": " << counts.dropped_ticks << ", \"published\": " << bridge.published()
            << ", \"max_abs_delta_u\": " << number_text(counts.max_abs_delta_u) << ", \"expirations\": "
            << mux.expirations() << ", \"operator_timeouts\": " << bridge.core().watchdog().trips()
            << ", \"outcomes\": {";
  const char* separator = "";
  for (const auto& [outcome, count] : mux.outcomes()) {
    std::cout << separator << '"' << outcome_name(outcome) << "\": " << count;
    separator = ", ";
  }
  std::cout << "}, \"bad_input\": {";
  separator = "";
  for (const auto& [key, count] : bridge.core().bad_input()) {
    std::cout << separator << '"' << key.first << '/' << key.second << "\": " << count;
    separator = ", ";
  }
  std::cout << "}}" << std::endl;
}

}  // namespace

int main(int argc, char** argv) {
  Options options;
  std::vector<TickInput> ticks;
  try {
    options = parse(argc, argv);
    ticks = read_replay(options.replay);
  } catch (const std::exception& error) {
    std::cerr << "fake_robot: " << error.what() << '\n';
    return 2;
  }
  try {
    BridgeConfig config;
    config.lcm_url = options.lcm_url;
    // lockstep: messages are handled at lockstep points only, as in the simulator's loop
    config.clock_mode = options.realtime ? cheetah_lcm::robot_state_t::CLOCK_REAL_TIME
                                         : cheetah_lcm::robot_state_t::CLOCK_LOCKSTEP;
    config.receive_every_tick = options.realtime;
    config.operator_source = options.operator_from_lcm ? OperatorSource::kLcm : OperatorSource::kTickInput;
    RobotBridge bridge(config);
    Replay replay(options, bridge);
    replay.run(ticks);
    print_summary(replay.counts(), bridge);
  } catch (const std::exception& error) {
    std::cerr << "fake_robot: " << error.what() << '\n';
    return 3;
  }
  return 0;
}
