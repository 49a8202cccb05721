#include "race_log.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

namespace rapid::server {

namespace {

// `{"a":1}` with `"seq":N,` (and more) inserted after the brace.
std::string with_prefix(const std::string& prefix, std::string_view body) {
  if (body.size() <= 2) return "{" + prefix + "}";
  std::string out;
  out.reserve(prefix.size() + body.size() + 2);
  out += '{';
  out += prefix;
  out += ',';
  out += body.substr(1);
  return out;
}

std::string message_type(std::string_view kind) {
  return kind == "plan" ? "plan_served" : std::string(kind);
}

}  // namespace

void RaceLog::record(const std::string& kind, const std::string& body) {
  std::lock_guard lock(mutex_);
  if (closed_) return;
  std::string error;
  const std::int64_t seq = store_->append_log(race_, kind, body, &error);
  if (seq <= 0) {
    spdlog::error("race {}: log append failed ({}): the {} record is not kept", race_, error, kind);
    return;
  }
  if (watchers_.empty()) return;
  const std::string message =
      with_prefix("\"type\":\"" + message_type(kind) + "\",\"seq\":" + std::to_string(seq), body);
  watchers_.erase(
      std::remove_if(watchers_.begin(), watchers_.end(),
                     [&](const std::shared_ptr<Watcher>& w) { return !w->send(message); }),
      watchers_.end());
}

std::int64_t RaceLog::watch(std::shared_ptr<Watcher> w) {
  // Under the lock no record is appended: every later record reaches the watcher live.
  std::lock_guard lock(mutex_);
  const std::int64_t last = store_->log_size(race_);
  if (closed_) {
    w->send(R"({"type":"race_deleted"})");
  } else {
    watchers_.push_back(std::move(w));
  }
  return last;
}

void RaceLog::unwatch(const Watcher* w) {
  std::lock_guard lock(mutex_);
  watchers_.erase(std::remove_if(watchers_.begin(), watchers_.end(),
                                 [&](const std::shared_ptr<Watcher>& x) { return x.get() == w; }),
                  watchers_.end());
}

void RaceLog::close() {
  std::vector<std::shared_ptr<Watcher>> watchers;
  {
    std::lock_guard lock(mutex_);
    closed_ = true;
    watchers.swap(watchers_);
  }
  for (auto& w : watchers) w->send(R"({"type":"race_deleted"})");
}

Expected<bool> RaceLog::read(std::int64_t from, std::int64_t limit,
                             const std::function<bool(const std::string&)>& visit) const {
  std::string error;
  const bool ok = store_->read_log(
      race_, std::max<std::int64_t>(from, 1), limit,
      [&](std::int64_t seq, std::string_view kind, std::string_view body) {
        return visit(with_prefix(
            "\"seq\":" + std::to_string(seq) + ",\"kind\":\"" + std::string(kind) + "\"", body));
      },
      &error);
  if (!ok) return api_error(500, "internal", "cannot read the log: " + error);
  return true;
}

Expected<std::int64_t> RaceLog::replay(std::int64_t from, std::int64_t to, std::int64_t limit,
                                       const std::function<void(std::string)>& visit) const {
  std::int64_t last = from - 1;
  std::string error;
  const bool ok = store_->read_log(
      race_, from, std::min(limit, to - from + 1),
      [&](std::int64_t seq, std::string_view kind, std::string_view body) {
        if (seq > to) return false;
        visit(with_prefix("\"type\":\"" + message_type(kind) + "\",\"seq\":" + std::to_string(seq) +
                              ",\"replay\":true",
                          body));
        last = seq;
        return true;
      },
      &error);
  if (!ok) return api_error(500, "internal", "cannot read the log: " + error);
  return last;
}

}  // namespace rapid::server
