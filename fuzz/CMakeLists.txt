# libFuzzer targets (clang only; -DRAPID_FUZZ=ON, preset "fuzz", scripts/fuzz.sh). Every
# library of the build is compiled with -fsanitize=fuzzer-no-link,address,undefined by the
# top-level CMakeLists when RAPID_FUZZ is on; the targets add the fuzzer's main.
set(RAPID_FUZZ_SECONDS 5 CACHE STRING "Seconds each target fuzzes in its ctest test")
set(RAPID_FUZZ_SEED 1 CACHE STRING "libFuzzer -seed of the ctest fuzz tests")

# The tests live in this directory (the fuzz build has no tests/): ctest --test-dir build/fuzz/fuzz.
enable_testing()

# Each target's seeds and regression cases are fuzz/corpus/<name without fuzz_>; ctest replays
# every file there, then fuzzes from them briefly (scripts/fuzz.sh SECONDS for long runs).
function(rapid_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  string(REPLACE "fuzz_" "" corpus ${name})
  set(run bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh)
  set(dirs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${corpus} ${CMAKE_CURRENT_BINARY_DIR}/work/${corpus})
  add_test(NAME ${name}_replay COMMAND ${run} replay $<TARGET_FILE:${name}> ${dirs})
  add_test(NAME ${name}_fuzz
           COMMAND ${run} fuzz $<TARGET_FILE:${name}> ${dirs} ${RAPID_FUZZ_SECONDS} ${RAPID_FUZZ_SEED})
  set_tests_properties(${name}_replay PROPERTIES TIMEOUT 300)
  set_tests_properties(${name}_fuzz PROPERTIES TIMEOUT 300 DEPENDS ${name}_replay)
endfunction()

# The readers the targets fuzz, compiled from the daemon's and rapid_io's own sources into
# libraries of this directory, so that the fuzz build compiles neither the HTTP server (Beast:
# 100 s for http_server.cpp alone under ASan), the registry, the workers nor the store. A reader
# that starts calling into another file of theirs fails to link here: add that file.
set(server_src ${PROJECT_SOURCE_DIR}/server/src)
add_library(fuzz_server_readers STATIC ${server_src}/config.cpp ${server_src}/json_in.cpp
                                       ${server_src}/race_engine.cpp ${server_src}/race_json.cpp
                                       ${server_src}/request_target.cpp ${server_src}/sim_json.cpp
                                       ${server_src}/worker_protocol.cpp ${server_src}/ws_message.cpp)
target_include_directories(fuzz_server_readers PUBLIC ${server_src}
                                                      ${PROJECT_SOURCE_DIR}/solver/io/include)
target_link_libraries(fuzz_server_readers PUBLIC rapid::solver rapid::sim rapid::io
                                                 nlohmann_json::nlohmann_json)
add_library(fuzz_track_reader STATIC ${PROJECT_SOURCE_DIR}/solver/io/src/track_files.cpp)
target_include_directories(fuzz_track_reader PUBLIC ${PROJECT_SOURCE_DIR}/solver/io/include)
target_link_libraries(fuzz_track_reader PUBLIC rapid::solver rapid::sim
                                        PRIVATE nlohmann_json::nlohmann_json)

rapid_add_fuzzer(fuzz_request_bodies fuzz_server_readers)
rapid_add_fuzzer(fuzz_ws_messages fuzz_server_readers)
rapid_add_fuzzer(fuzz_request_target fuzz_server_readers)
rapid_add_fuzzer(fuzz_track_files fuzz_track_reader)
rapid_add_fuzzer(fuzz_config fuzz_server_readers)
rapid_add_fuzzer(fuzz_tournament_shards rapid::io)
