// libFuzzer target: the daemon's config file reader.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rapid::server::ServerConfig config;
  (void)rapid::server::read_config_json(std::string_view(reinterpret_cast<const char*>(data), size),
                                        &config);
  return 0;
}
