#include "cheetah_bridge/wire.hpp"

#include <cmath>
#include <cstring>

#include "cheetah_lcm/adapter_status_t.hpp"
#include "cheetah_lcm/command_tape_t.hpp"
#include "cheetah_lcm/ground_truth_t.hpp"
#include "cheetah_lcm/robot_state_t.hpp"
#include "cheetah_lcm/velocity_command_t.hpp"

namespace cheetah_bridge {

namespace {

constexpr size_t kFingerprintBytes = 8;
// command_tape_t up to num_steps: fingerprint, 4 int64, double, int8, int32.
constexpr size_t kTapeHeaderBytes = kFingerprintBytes + 4 * 8 + 8 + 1 + 4;
constexpr size_t kTapeStepBytes = 3 * 8;

std::vector<std::vector<uint8_t>> project_fingerprints() {
  return {packed_fingerprint(cheetah_lcm::robot_state_t::getHash()),
          packed_fingerprint(cheetah_lcm::velocity_command_t::getHash()),
          packed_fingerprint(cheetah_lcm::command_tape_t::getHash()),
          packed_fingerprint(cheetah_lcm::adapter_status_t::getHash()),
          packed_fingerprint(cheetah_lcm::ground_truth_t::getHash())};
}

// too_short, wrong_type or unknown_type when the bytes do not start as a message of this hash.
std::string fingerprint_problem(const uint8_t* bytes, size_t size, int64_t hash) {
  if (size < kFingerprintBytes) return "too_short";
  if (std::memcmp(bytes, packed_fingerprint(hash).data(), kFingerprintBytes) == 0) return "";
  for (const auto& known : project_fingerprints()) {
    if (std::memcmp(bytes, known.data(), kFingerprintBytes) == 0) return "wrong_type";
  }
  return "unknown_type";
}

int32_t big_endian_int32(const uint8_t* bytes) {
  return static_cast<int32_t>((uint32_t{bytes[0]} << 24) | (uint32_t{bytes[1]} << 16) | (uint32_t{bytes[2]} << 8) |
                              uint32_t{bytes[3]});
}

// What the Python decoder says of a tape's length: truncated, trailing_bytes, bad_length or "".
std::string tape_length_problem(const uint8_t* bytes, size_t size) {
  if (size < kTapeHeaderBytes) return "truncated";
  const int64_t num_steps = big_endian_int32(bytes + kTapeHeaderBytes - 4);
  const size_t steps = num_steps > 0 ? static_cast<size_t>(num_steps) : 0;
  const size_t expected = kTapeHeaderBytes + steps * kTapeStepBytes;
  if (size < expected) return "truncated";
  if (size > expected) return "trailing_bytes";
  return num_steps < 0 ? "bad_length" : "";
}

}  // namespace

std::vector<uint8_t> packed_fingerprint(int64_t hash) {
  std::vector<uint8_t> bytes(kFingerprintBytes);
  const uint64_t value = static_cast<uint64_t>(hash);
  for (size_t i = 0; i < kFingerprintBytes; ++i) bytes[i] = static_cast<uint8_t>(value >> (8 * (7 - i)));
  return bytes;
}

bool OperatorCommand::estop() const { return (flags & cheetah_lcm::velocity_command_t::FLAG_ESTOP) != 0; }

Decoded<CommandTape> decode_tape(const void* data, size_t size) {
  const auto* bytes = static_cast<const uint8_t*>(data);
  std::string problem = fingerprint_problem(bytes, size, cheetah_lcm::command_tape_t::getHash());
  if (problem.empty()) problem = tape_length_problem(bytes, size);
  if (!problem.empty()) return {std::nullopt, problem};
  cheetah_lcm::command_tape_t message{};
  if (message.decode(data, 0, static_cast<int>(size)) != static_cast<int>(size)) return {std::nullopt, "truncated"};
  CommandTape tape;
  tape.sequence = message.sequence;
  tape.answers_sequence = message.answers_sequence;
  tape.answers_utime = message.answers_utime;
  tape.step_s = message.step_s;
  tape.policy = message.policy;
  bool finite = std::isfinite(message.step_s);
  for (const auto& row : message.delta_u) {
    Command step{row[0], row[1], row[2]};
    for (double value : step) finite = finite && std::isfinite(value);
    tape.delta_u.push_back(step);
  }
  if (!finite) return {std::nullopt, "non_finite"};
  return {tape, ""};
}

Decoded<OperatorCommand> decode_operator(const void* data, size_t size) {
  const auto* bytes = static_cast<const uint8_t*>(data);
  const std::string problem = fingerprint_problem(bytes, size, cheetah_lcm::velocity_command_t::getHash());
  if (!problem.empty()) return {std::nullopt, problem};
  cheetah_lcm::velocity_command_t message{};
  const int used = message.decode(data, 0, static_cast<int>(size));
  if (used < 0) return {std::nullopt, "truncated"};
  if (static_cast<size_t>(used) != size) return {std::nullopt, "trailing_bytes"};
  OperatorCommand command{message.utime, message.sequence, {message.command[0], message.command[1],
                                                              message.command[2]}, message.flags};
  for (double value : command.command) {
    if (!std::isfinite(value)) return {std::nullopt, "non_finite"};
  }
  return {command, ""};
}

}  // namespace cheetah_bridge
