# C++ client of the daemon's public HTTP/JSON + WebSocket API (docs/api.md); nothing of solver/ or
# server/. Boost.Beast for both (header-only), nlohmann-json kept out of the public headers.
find_package(Boost 1.74 REQUIRED)

add_library(rapid_client STATIC
  src/client.cpp
  src/codec.cpp
  src/stream.cpp
)
add_library(rapid::client ALIAS rapid_client)
target_include_directories(rapid_client PUBLIC include PRIVATE src)
target_link_libraries(rapid_client PRIVATE Boost::boost nlohmann_json::nlohmann_json
                                   PUBLIC Threads::Threads)
target_compile_options(rapid_client PRIVATE -Wall -Wextra -Wno-unused-parameter)

add_executable(rapid_plan_once examples/plan_once.cpp)
target_link_libraries(rapid_plan_once PRIVATE rapid::client)
set_target_properties(rapid_plan_once PROPERTIES OUTPUT_NAME plan_once)
