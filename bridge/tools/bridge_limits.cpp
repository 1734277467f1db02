// Prints the limits the bridge is compiled with, as one JSON object: SafetyConfig{}'s fields and the
// mux's max_delta_u. tests/test_bridge.py compares them with config/safety.yaml.
//
//   bridge_limits
#include <iostream>

#include "cheetah_bridge/robot_bridge.hpp"
#include "replay_format.hpp"

using namespace cheetah_bridge;

namespace {

void print(const char* name, double value, const char* separator = ", ") {
  std::cout << '"' << name << "\": " << number_text(value) << separator;
}

void print(const char* name, const Command& values, const char* separator = ", ") {
  std::cout << '"' << name << "\": [" << number_text(values[0]) << ", " << number_text(values[1]) << ", "
            << number_text(values[2]) << "]" << separator;
}

}  // namespace

int main() {
  const SafetyConfig safety;
  const CommandMuxConfig mux;
  std::cout << "{\"enabled\": " << (safety.enabled ? "true" : "false") << ", ";
  print("max_roll_rad", safety.max_roll_rad);
  print("max_pitch_rad", safety.max_pitch_rad);
  print("max_delta_u", safety.max_delta_u);
  print("max_delta_u_step", safety.max_delta_u_step);
  print("hold_s", safety.hold_s);
  print("operator_timeout_s", safety.operator_timeout_s);
  print("operator_stop_deceleration", safety.operator_stop_deceleration);
  print("mux_max_delta_u", mux.max_delta_u, "}\n");
  return 0;
}
