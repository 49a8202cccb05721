#include "log_context.hpp"

#include <spdlog/pattern_formatter.h>
#include <spdlog/spdlog.h>

namespace rapid::server {

namespace {

thread_local std::string current_request;

class RequestFlag : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg&, const std::tm&,
              spdlog::memory_buf_t& dest) override {
    const std::string text = current_request.empty() ? "[-]" : "[req " + current_request + "]";
    dest.append(text.data(), text.data() + text.size());
  }
  std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<RequestFlag>();
  }
};

}  // namespace

void set_log_request_id(std::string id) {
  current_request = std::move(id);
}

void install_log_pattern() {
  auto formatter = std::make_unique<spdlog::pattern_formatter>();
  formatter->add_flag<RequestFlag>('*').set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %* %v");
  spdlog::set_formatter(std::move(formatter));
}

}  // namespace rapid::server
