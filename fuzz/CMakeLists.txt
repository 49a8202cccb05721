# libFuzzer targets (clang only; -DRAPID_FUZZ=ON, preset "fuzz", scripts/fuzz.sh). Every
# library of the build is compiled with -fsanitize=fuzzer-no-link,address,undefined by the
# top-level CMakeLists when RAPID_FUZZ is on; the targets add the fuzzer's main.
function(rapid_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

rapid_add_fuzzer(fuzz_request_bodies rapid::server rapid::solver nlohmann_json::nlohmann_json)
target_include_directories(fuzz_request_bodies PRIVATE ${PROJECT_SOURCE_DIR}/server/src)
rapid_add_fuzzer(fuzz_track_files rapid::io rapid::solver)
rapid_add_fuzzer(fuzz_config rapid::server nlohmann_json::nlohmann_json)
target_include_directories(fuzz_config PRIVATE ${PROJECT_SOURCE_DIR}/server/src)
