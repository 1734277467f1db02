// The text format shared by mux_replay and fake_robot: one event a line.
//
//   tick UTIME STATUS OVERRUN ESTOP u[3] p[3] vWorld[3] vBody[3] rpy[3] omegaBody[3] omegaWorld[3]
//        quat[4] contact_phase[4] stance_progress[4]
//   tape HEX        command_tape_t bytes as received on adapter_tape (any bytes, bad ones too)
//   operator HEX    velocity_command_t bytes as received on operator_command
//
// STATUS is 0 ok, 1 standing up, 2 fallen; OVERRUN and ESTOP are 0 or 1. Numbers are anything
// strtod reads (Python's repr of a float round-trips exactly, nan and inf included).
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <istream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "cheetah_bridge/robot_bridge.hpp"

namespace cheetah_bridge {

inline std::string to_hex(const std::vector<uint8_t>& bytes) {
  static const char digits[] = "0123456789abcdef";
  std::string text;
  for (uint8_t byte : bytes) {
    text.push_back(digits[byte >> 4]);
    text.push_back(digits[byte & 15]);
  }
  return text;
}

inline std::vector<uint8_t> from_hex(const std::string& text, int line_number) {
  if (text.size() % 2 != 0) {
    throw std::runtime_error("line " + std::to_string(line_number) + ": odd number of hex digits");
  }
  std::vector<uint8_t> bytes;
  for (size_t i = 0; i < text.size(); i += 2) {
    char* end = nullptr;
    const std::string pair = text.substr(i, 2);
    const long value = std::strtol(pair.c_str(), &end, 16);
    if (*end != '\0') throw std::runtime_error("line " + std::to_string(line_number) + ": bad hex '" + pair + "'");
    bytes.push_back(static_cast<uint8_t>(value));
  }
  return bytes;
}

class Tokens {
 public:
  Tokens(std::istringstream& stream, int line_number) : stream_(stream), line_(line_number) {}
  std::string word() {
    std::string token;
    if (!(stream_ >> token)) throw std::runtime_error("line " + std::to_string(line_) + ": too few fields");
    return token;
  }
  double number() {
    const std::string token = word();
    char* end = nullptr;
    const double value = std::strtod(token.c_str(), &end);
    if (*end != '\0') throw std::runtime_error("line " + std::to_string(line_) + ": not a number: '" + token + "'");
    return value;
  }
  int64_t integer() {
    const std::string token = word();
    char* end = nullptr;
    const long long value = std::strtoll(token.c_str(), &end, 10);
    if (*end != '\0') throw std::runtime_error("line " + std::to_string(line_) + ": not an integer: '" + token + "'");
    return value;
  }
  template <size_t N>
  void numbers(std::array<double, N>& values) {
    for (double& value : values) value = number();
  }
  void end() {
    std::string extra;
    if (stream_ >> extra) throw std::runtime_error("line " + std::to_string(line_) + ": unexpected '" + extra + "'");
  }

 private:
  std::istringstream& stream_;
  int line_;
};

// The fields of a tick line after the word "tick".
inline TickInput parse_tick(Tokens& tokens) {
  TickInput input;
  input.utime = tokens.integer();
  const int64_t status = tokens.integer();
  if (status < 0 || status > 2) throw std::runtime_error("controller status must be 0, 1 or 2");
  input.status = static_cast<ControllerStatus>(status);
  input.deadline_overrun = tokens.integer() != 0;
  input.estop = tokens.integer() != 0;
  tokens.numbers(input.command_operator);
  Estimate& e = input.estimate;
  tokens.numbers(e.p);
  tokens.numbers(e.vWorld);
  tokens.numbers(e.vBody);
  tokens.numbers(e.rpy);
  tokens.numbers(e.omegaBody);
  tokens.numbers(e.omegaWorld);
  tokens.numbers(e.quat);
  tokens.numbers(input.contact_phase);
  tokens.numbers(input.stance_progress);
  tokens.end();
  return input;
}

// Calls on_event(kind, tokens, line_number) for each non-empty, non-comment line.
inline void for_each_event(std::istream& input,
                           const std::function<void(const std::string&, Tokens&, int)>& on_event) {
  std::string line;
  int line_number = 0;
  while (std::getline(input, line)) {
    ++line_number;
    std::istringstream stream(line);
    Tokens tokens(stream, line_number);
    std::string kind;
    if (!(stream >> kind) || kind[0] == '#') continue;
    on_event(kind, tokens, line_number);
  }
}

inline std::vector<uint8_t> encoded(const cheetah_lcm::robot_state_t& message) {
  std::vector<uint8_t> bytes(static_cast<size_t>(message.getEncodedSize()));
  message.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  return bytes;
}

inline std::string number_text(double value) {
  char text[40];
  std::snprintf(text, sizeof text, "%.17g", value);
  return text;
}

}  // namespace cheetah_bridge
