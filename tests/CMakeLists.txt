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
