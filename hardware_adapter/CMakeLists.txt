# The hardware adapter (docs/api.md's client side): mocap in, plans from the daemon through
# rapid::client, waypoints out. Nothing of solver/ or server/.
find_package(spdlog REQUIRED)

add_library(rapid_adapter_lib STATIC
  src/config.cpp
  src/control_loop.cpp
  src/daemon.cpp
  src/estimator.cpp
  src/geometry.cpp
  src/replay.cpp
  src/sim.cpp
)
add_library(rapid::adapter ALIAS rapid_adapter_lib)
target_include_directories(rapid_adapter_lib PUBLIC include)
target_link_libraries(rapid_adapter_lib PUBLIC rapid::client spdlog::spdlog
                                        PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(rapid_adapter_lib PRIVATE -Wall -Wextra -Wno-unused-parameter)

add_executable(rapid_adapter apps/main.cpp)
target_link_libraries(rapid_adapter PRIVATE rapid::adapter CLI11::CLI11)
set_target_properties(rapid_adapter PROPERTIES OUTPUT_NAME rapid-adapter)
