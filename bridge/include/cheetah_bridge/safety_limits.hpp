// Generated from config/safety.yaml by python -m tools.operate.gen_bridge_limits: do not edit.
// tests/test_bridge.py regenerates it and checks the compiled bridge's limits against the YAML.
#pragma once

#include <array>

namespace cheetah_bridge::safety_yaml {

inline constexpr bool enabled = true;
inline constexpr double max_roll_rad = 0.5;
inline constexpr double max_pitch_rad = 0.5;
inline constexpr std::array<double, 3> max_delta_u = {1.0, 0.6, 0.4};
inline constexpr std::array<double, 3> max_delta_u_step = {0.5, 0.25, 0.25};
inline constexpr double hold_s = 1.0;
inline constexpr double estop_joint_damping_nms = 2.0;
inline constexpr double operator_timeout_s = 0.5;
inline constexpr std::array<double, 3> operator_stop_deceleration = {4.0, 2.0, 2.0};

}  // namespace cheetah_bridge::safety_yaml
