find_package(doctest REQUIRED)

add_library(rapid_doctest_main OBJECT doctest_main.cpp)
target_link_libraries(rapid_doctest_main PUBLIC doctest::doctest)

# One executable per area so that ctest -j runs them in parallel.
function(rapid_add_test name)
  add_executable(${name} unit/${name}.cpp)
  target_link_libraries(${name} PRIVATE rapid_doctest_main rapid::solver rapid::io doctest::doctest
                                        nlohmann_json::nlohmann_json)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/solver/src)
  target_compile_definitions(${name} PRIVATE RAPID_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                             RAPID_CLI="$<TARGET_FILE:rapid>")
  add_test(NAME ${name} COMMAND ${name})
endfunction()

rapid_add_test(test_track)
rapid_add_test(test_track_files)
rapid_add_test(test_derivatives)
rapid_add_test(test_planner)
rapid_add_test(test_certificate)
rapid_add_test(test_scenarios)
rapid_add_test(test_simulator)
rapid_add_test(test_cli)
rapid_add_test(test_seibr)
rapid_add_test(test_tournament)
target_link_libraries(test_derivatives PRIVATE PkgConfig::IPOPT)
target_link_libraries(test_certificate PRIVATE PkgConfig::IPOPT)
add_dependencies(test_cli rapid)
add_dependencies(test_tournament rapid)

# The store links no solver: its own executable. SQLite directly too, to tamper with files.
find_package(SQLite3 REQUIRED)
add_executable(test_store unit/test_store.cpp)
target_link_libraries(test_store PRIVATE rapid_doctest_main rapid::store doctest::doctest
                                         SQLite::SQLite3 Threads::Threads)
add_test(NAME test_store COMMAND test_store)

# Micro-benchmark of the store's hot path (not a test): prints JSON.
add_executable(bench_store bench/bench_store.cpp)
target_link_libraries(bench_store PRIVATE rapid::store)
