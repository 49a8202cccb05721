#include "frame.hpp"

#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>
#include <cerrno>

namespace rapid::server {

namespace {

bool write_all(int fd, const char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t n = ::send(fd, data, size, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

bool read_all(int fd, char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t n = ::read(fd, data, size);
    if (n == 0) return false;
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

}  // namespace

bool write_frame(int fd, std::string_view header, std::string_view body) {
  std::string buffer;
  const std::size_t size = header.size() + (body.empty() ? 0 : 1 + body.size());
  if (size > kMaxFrameBytes) return false;
  buffer.reserve(4 + size);
  const auto n = static_cast<std::uint32_t>(size);
  for (int k = 0; k < 4; ++k) buffer.push_back(static_cast<char>((n >> (8 * k)) & 0xff));
  buffer.append(header);
  if (!body.empty()) {
    buffer.push_back('\n');
    buffer.append(body);
  }
  return write_all(fd, buffer.data(), buffer.size());
}

bool read_frame(int fd, Frame* out) {
  unsigned char len[4];
  if (!read_all(fd, reinterpret_cast<char*>(len), 4)) return false;
  const std::uint32_t n = len[0] | (len[1] << 8) | (len[2] << 16) | (std::uint32_t{len[3]} << 24);
  if (n > kMaxFrameBytes) {
    errno = EMSGSIZE;
    return false;
  }
  std::string payload(n, '\0');
  if (!read_all(fd, payload.data(), n)) return false;
  // The header is JSON text: a raw newline cannot occur inside it (dump() escapes them).
  const auto cut = payload.find('\n');
  if (cut == std::string::npos) {
    out->header = std::move(payload);
    out->body.clear();
  } else {
    out->header = payload.substr(0, cut);
    out->body = payload.substr(cut + 1);
  }
  return true;
}

}  // namespace rapid::server
