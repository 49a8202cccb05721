cmake_minimum_required(VERSION 3.22)
project(rapid VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(RAPID_BUILD_TESTS "Build the test suite" ON)
option(RAPID_ASAN "Build with AddressSanitizer and UBSan" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

if(RAPID_ASAN)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)

add_subdirectory(solver)
add_subdirectory(solver/io)
add_subdirectory(server/store)
add_subdirectory(server)
add_subdirectory(clients/cpp)
add_subdirectory(hardware_adapter)
add_subdirectory(apps/rapid)

if(RAPID_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
