// Decoding of received LCM bytes into plain values, never throwing: the C++ counterpart of
// lcm_types/wire.py and lcm_types/receiving.py for the two channels the robot reads.
//
// A bad packet gets one of the Python reason kinds (too_short, unknown_type, wrong_type,
// truncated, trailing_bytes, bad_length, non_finite), checked in the same order. The array
// length of a tape is checked against the bytes before the generated decoder runs, because that
// decoder resizes its vector to whatever length the packet claims.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "cheetah_bridge/command_mux.hpp"

namespace cheetah_bridge {

// A decoded velocity_command_t.
struct OperatorCommand {
  int64_t utime = 0;
  int64_t sequence = 0;
  Command command{};
  int32_t flags = 0;  // velocity_command_t::FLAG_* bits
  bool estop() const;
};

template <typename T>
struct Decoded {
  std::optional<T> value;
  std::string bad_kind;  // empty when value is set
};

Decoded<CommandTape> decode_tape(const void* data, size_t size);
Decoded<OperatorCommand> decode_operator(const void* data, size_t size);

// The 8-byte fingerprint an encoded message of the type with this hash starts with.
std::vector<uint8_t> packed_fingerprint(int64_t hash);

}  // namespace cheetah_bridge
