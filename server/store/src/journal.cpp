#include "journal.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

namespace rapid::store {
namespace {

constexpr std::uint32_t kMagic = 0x314C4A52;  // "RJL1" in the file (little-endian)
constexpr std::size_t kHeaderBytes = 12;      // magic, payload length, CRC
constexpr std::size_t kFixedPayload = 20;     // pos, seq, kind length

// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320), table-driven.
struct CrcTable {
  std::uint32_t t[256];
  constexpr CrcTable() : t() {
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
  }
};
constexpr CrcTable kCrc;

std::uint32_t crc32(const char* data, std::size_t n) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) {
    c = kCrc.t[(c ^ static_cast<unsigned char>(data[i])) & 0xFFu] ^ (c >> 8);
  }
  return c ^ 0xFFFFFFFFu;
}

template <class T>
void put(std::string& out, T v) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));
  out.append(bytes, sizeof(T));
}

template <class T>
T get(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

std::string errno_text() {
  return std::strerror(errno);
}

// Reads the whole file; false on a read error.
bool read_all(int fd, std::string* out) {
  out->clear();
  char chunk[1 << 16];
  for (;;) {
    const ssize_t n = ::pread(fd, chunk, sizeof chunk, static_cast<off_t>(out->size()));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return false;
    if (n == 0) return true;
    out->append(chunk, static_cast<std::size_t>(n));
  }
}

// Decodes the intact records at the start of `data`; returns the bytes they span (the rest, a
// torn or damaged tail, is ignored).
std::size_t decode(const std::string& data, int file, std::vector<JournalRecord>* out) {
  std::size_t at = 0;
  while (data.size() - at >= kHeaderBytes) {
    const char* p = data.data() + at;
    if (get<std::uint32_t>(p) != kMagic) break;
    const std::uint32_t length = get<std::uint32_t>(p + 4);
    if (length < kFixedPayload || length > data.size() - at - kHeaderBytes) break;
    const char* payload = p + kHeaderBytes;
    if (crc32(payload, length) != get<std::uint32_t>(p + 8)) break;
    const std::uint32_t kind_length = get<std::uint32_t>(payload + 16);
    if (kind_length > length - kFixedPayload) break;
    JournalRecord r;
    r.pos = get<std::int64_t>(payload);
    r.seq = get<std::int64_t>(payload + 8);
    r.kind.assign(payload + kFixedPayload, kind_length);
    r.body.assign(payload + kFixedPayload + kind_length, length - kFixedPayload - kind_length);
    r.file = file;
    out->push_back(std::move(r));
    at += kHeaderBytes + length;
  }
  return at;
}

}  // namespace

std::unique_ptr<Journal> Journal::open(const std::string& dir,
                                       std::vector<JournalRecord>* recovered, std::string* error) {
  std::unique_ptr<Journal> j(new Journal());
  std::string data;
  for (int k = 0; k < 2; ++k) {
    File& f = j->files_[static_cast<std::size_t>(k)];
    f.path = (std::filesystem::path(dir) / ("rapid.journal." + std::to_string(k))).string();
    f.fd = ::open(f.path.c_str(), O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC, 0600);
    if (f.fd < 0) {
      if (error) *error = f.path + ": cannot open the log journal: " + errno_text();
      return nullptr;
    }
    if (k == 0 && ::flock(f.fd, LOCK_EX | LOCK_NB) != 0) {
      if (error) {
        *error = f.path + (errno == EWOULDBLOCK
                               ? ": the store is in use by another process (or another store "
                                 "object in this one): one daemon per state directory"
                               : ": cannot lock the log journal: " + errno_text());
      }
      return nullptr;
    }
    if (!read_all(f.fd, &data)) {
      if (error) *error = f.path + ": cannot read the log journal: " + errno_text();
      return nullptr;
    }
    const std::size_t before = recovered->size();
    f.bytes = static_cast<std::int64_t>(decode(data, k, recovered));
    f.records = static_cast<std::int64_t>(recovered->size() - before);
    // Cut a torn tail off now, so later appends follow the last intact record.
    if (f.bytes != static_cast<std::int64_t>(data.size()) && ::ftruncate(f.fd, f.bytes) != 0) {
      if (error) *error = f.path + ": cannot cut a damaged tail off: " + errno_text();
      return nullptr;
    }
  }
  return j;
}

Journal::~Journal() {
  for (File& f : files_) {
    if (f.fd >= 0) ::close(f.fd);  // closing releases the lock
  }
}

int Journal::append(std::int64_t pos, std::int64_t seq, std::string_view kind,
                    std::string_view body, std::string* error) {
  const std::size_t length = kFixedPayload + kind.size() + body.size();
  if (length > 0xFFFFFFF0u) {
    if (error) *error = "a log record over 4 GB";
    return -1;
  }
  buffer_.clear();
  buffer_.reserve(kHeaderBytes + length);
  put<std::uint32_t>(buffer_, kMagic);
  put<std::uint32_t>(buffer_, static_cast<std::uint32_t>(length));
  put<std::uint32_t>(buffer_, 0);  // the CRC, filled in below
  put<std::int64_t>(buffer_, pos);
  put<std::int64_t>(buffer_, seq);
  put<std::uint32_t>(buffer_, static_cast<std::uint32_t>(kind.size()));
  buffer_.append(kind);
  buffer_.append(body);
  const std::uint32_t crc = crc32(buffer_.data() + kHeaderBytes, length);
  std::memcpy(buffer_.data() + 8, &crc, sizeof crc);

  File& f = files_[static_cast<std::size_t>(active_)];
  std::size_t written = 0;
  while (written < buffer_.size()) {
    const ssize_t n = ::write(f.fd, buffer_.data() + written, buffer_.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      if (error) *error = f.path + ": appending to the log journal: " + errno_text();
      // No partial record may stay: later records would be unreadable behind it.
      if (::ftruncate(f.fd, f.bytes) != 0 && error) {
        *error += "; and cutting the partial record off failed: " + errno_text();
      }
      return -1;
    }
    written += static_cast<std::size_t>(n);
  }
  f.bytes += static_cast<std::int64_t>(written);
  ++f.records;
  return active_;
}

void Journal::switch_if_empty() {
  const int other = 1 - active_;
  if (files_[static_cast<std::size_t>(other)].records == 0) active_ = other;
}

void Journal::mark_folded(int file, std::int64_t n) {
  files_[static_cast<std::size_t>(file)].folded += n;
}

bool Journal::truncate(File& f) {
  if (::ftruncate(f.fd, 0) != 0) return false;  // retried at the next fold
  f.bytes = f.records = f.folded = 0;
  return true;
}

void Journal::truncate_folded() {
  for (File& f : files_) {
    if (f.records > 0 && f.folded >= f.records) truncate(f);
  }
}

void Journal::truncate_all() {
  for (File& f : files_) {
    f.folded = f.records;
    if (f.bytes > 0 || f.records > 0) truncate(f);
  }
}

std::int64_t Journal::unfolded() const {
  std::int64_t n = 0;
  for (const File& f : files_) n += f.records - f.folded;
  return n;
}

bool Journal::empty() const {
  return files_[0].bytes == 0 && files_[1].bytes == 0;
}

}  // namespace rapid::store
