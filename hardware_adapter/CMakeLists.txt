# The hardware adapter (docs/api.md's client side): mocap in, plans from the daemon through
# rapid::client, waypoints out; the `sim` source and sink on sim/'s plant (rapid::sim_plant, which
# links no solver). Nothing of solver/ or server/.
find_package(spdlog REQUIRED)

add_library(rapid_adapter_lib STATIC
  src/config.cpp
  src/control_loop.cpp
  src/daemon.cpp
  src/estimator.cpp
  src/geometry.cpp
  src/keepalive_sink.cpp
  src/replay.cpp
  src/sim.cpp
)
add_library(rapid::adapter ALIAS rapid_adapter_lib)
target_include_directories(rapid_adapter_lib PUBLIC include)
target_link_libraries(rapid_adapter_lib PUBLIC rapid::client rapid::sim_plant spdlog::spdlog
                                        PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(rapid_adapter_lib PRIVATE -Wall -Wextra -Wno-unused-parameter)

add_executable(rapid_adapter apps/main.cpp)
target_link_libraries(rapid_adapter PRIVATE rapid::adapter CLI11::CLI11)
set_target_properties(rapid_adapter PROPERTIES OUTPUT_NAME rapid-adapter)

# The ROS1 parts (ros-tf source, crazyswarm-ros sink) with Debian's roscpp, no catkin: Crazyswarm's
# message and services are written by hand with their md5 sums (ros/crazyswarm_msgs.hpp). ROS's
# generated headers use std::allocator::rebind, gone in C++20: this target is C++17.
pkg_check_modules(ROSCPP QUIET IMPORTED_TARGET roscpp)
set(_rapid_ros_default OFF)
if(ROSCPP_FOUND AND EXISTS /usr/include/tf2_msgs/TFMessage.h AND EXISTS /usr/include/std_srvs/Empty.h)
  set(_rapid_ros_default ON)
endif()
option(RAPID_ADAPTER_ROS "Build the adapter's ROS source and sink (roscpp)" ${_rapid_ros_default})
if(RAPID_ADAPTER_ROS)
  if(NOT ROSCPP_FOUND)
    message(FATAL_ERROR "RAPID_ADAPTER_ROS needs roscpp (scripts/install_deps.sh)")
  endif()
  add_library(rapid_adapter_ros STATIC ros/ros_parts.cpp)
  set_target_properties(rapid_adapter_ros PROPERTIES CXX_STANDARD 17)
  target_include_directories(rapid_adapter_ros PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(rapid_adapter_ros PUBLIC rapid::adapter PRIVATE PkgConfig::ROSCPP)
  target_link_libraries(rapid_adapter PRIVATE rapid_adapter_ros)
  target_compile_definitions(rapid_adapter PRIVATE RAPID_ADAPTER_HAVE_ROS=1)
endif()
