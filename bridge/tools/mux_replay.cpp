// Plays a file of events (tools/replay_format.hpp) through BridgeCore and prints what it did:
//
//   tape RESULT | operator RESULT
//   tick SEQUENCE command[3] delta_u[3] TAPE_SEQUENCE TAPE_STEP STATUS FLAGS ESTOP STATE_HEX
//   count outcome NAME N | count expirations N | count safety_failures N | count bad CHANNEL KIND N
//
// Used by tests/test_bridge.py to compare the C++ mux with robot_sim's on the same events.
//   mux_replay EVENTS_FILE   (or - for stdin)
#include <fstream>
#include <iostream>

#include "replay_format.hpp"

using namespace cheetah_bridge;

namespace {

void print_tick(const TickOutput& out, const cheetah_lcm::robot_state_t& message) {
  std::cout << "tick " << out.sequence;
  for (double value : out.command) std::cout << ' ' << number_text(value);
  for (double value : out.playback.delta_u) std::cout << ' ' << number_text(value);
  std::cout << ' ' << out.playback.tape_sequence << ' ' << out.playback.tape_step << ' ' << int{out.status} << ' '
            << out.flags << ' ' << (out.estop ? 1 : 0) << ' ' << to_hex(encoded(message)) << '\n';
}

void print_counts(const BridgeCore& core) {
  for (const auto& [outcome, count] : core.safe_mux().mux().outcomes()) {
    std::cout << "count outcome " << outcome_name(outcome) << ' ' << count << '\n';
  }
  std::cout << "count expirations " << core.safe_mux().mux().expirations() << '\n';
  std::cout << "count safety_failures " << core.safe_mux().checker().failures() << '\n';
  for (const auto& [key, count] : core.bad_input()) {
    std::cout << "count bad " << key.first << ' ' << key.second << ' ' << count << '\n';
  }
}

int replay(std::istream& input) {
  BridgeConfig config;
  config.operator_source = OperatorSource::kLcm;  // u from the operator bytes, watched, as the Python robot loop
  BridgeCore core(config);
  cheetah_lcm::robot_state_t message;
  for_each_event(input, [&](const std::string& kind, Tokens& tokens, int line_number) {
    if (kind == "tick") {
      print_tick(core.tick(parse_tick(tokens), &message), message);
    } else if (kind == "tape" || kind == "operator") {
      const std::vector<uint8_t> bytes = from_hex(tokens.word(), line_number);
      tokens.end();
      const std::string result = kind == "tape" ? core.receive_tape(bytes.data(), bytes.size())
                                                : core.receive_operator(bytes.data(), bytes.size());
      std::cout << kind << ' ' << result << '\n';
    } else {
      throw std::runtime_error("line " + std::to_string(line_number) + ": unknown event '" + kind +
                               "' (expected tick, tape or operator)");
    }
  });
  print_counts(core);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: mux_replay EVENTS_FILE (or - for stdin)\n";
    return 2;
  }
  try {
    if (std::string(argv[1]) == "-") return replay(std::cin);
    std::ifstream file(argv[1]);
    if (!file) {
      std::cerr << "mux_replay: cannot open " << argv[1] << '\n';
      return 2;
    }
    return replay(file);
  } catch (const std::exception& error) {
    std::cerr << "mux_replay: " << error.what() << '\n';
    return 1;
  }
}
