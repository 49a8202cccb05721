# The planning daemon: HTTP/JSON + WebSocket adapter around the solver (docs/api.md).
find_package(Boost 1.74 REQUIRED)
find_package(spdlog REQUIRED)


add_library(rapid_server STATIC
  src/admission.cpp
  src/config.cpp
  src/frame.cpp
  src/http_server.cpp
  src/json_in.cpp
  src/local_race.cpp
  src/log_context.cpp
  src/metrics.cpp
  src/openapi.cpp
  src/race_engine.cpp
  src/race_json.cpp
  src/race_log.cpp
  src/registry.cpp
  src/request_target.cpp
  src/routes.cpp
  src/serve.cpp
  src/sim_json.cpp
  src/tournament_workers.cpp
  src/worker.cpp
  src/worker_pool.cpp
  src/worker_protocol.cpp
  src/worker_race.cpp
  src/ws_message.cpp
)
add_library(rapid::server ALIAS rapid_server)
target_include_directories(rapid_server PUBLIC include PRIVATE src)
target_link_libraries(rapid_server
  PUBLIC rapid::solver rapid::sim
  PRIVATE rapid::io rapid::store nlohmann_json::nlohmann_json spdlog::spdlog Boost::boost
          Threads::Threads)
target_compile_definitions(rapid_server PRIVATE
  RAPID_VERSION="${PROJECT_VERSION}"
  RAPID_WEB_ROOT="${PROJECT_SOURCE_DIR}/web_static"
  BOOST_BEAST_USE_STD_STRING_VIEW)
target_compile_options(rapid_server PRIVATE -Wall -Wextra -Wno-unused-parameter)
