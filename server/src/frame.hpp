#pragma once
// Framing of the daemon <-> worker channel (a Unix socket pair): each message is a little-endian
// u32 length and that many bytes: a JSON header, then optionally '\n' and a body (JSON text the
// parent forwards without parsing it again).
#include <cstdint>
#include <string>
#include <string_view>

namespace rapid::server {

inline constexpr std::uint32_t kMaxFrameBytes = 64u << 20;

struct Frame {
  std::string header;
  std::string body;  // may be empty
};

// Blocking; false on EOF or error (errno set). Safe to call from one writer at a time.
bool write_frame(int fd, std::string_view header, std::string_view body = {});
bool read_frame(int fd, Frame* out);

}  // namespace rapid::server
