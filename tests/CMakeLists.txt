find_package(doctest REQUIRED)

add_library(rapid_doctest_main OBJECT doctest_main.cpp)
target_link_libraries(rapid_doctest_main PUBLIC doctest::doctest)

# One executable per area so that ctest -j runs them in parallel.
function(rapid_add_test name)
  add_executable(${name} unit/${name}.cpp)
  target_link_libraries(${name} PRIVATE rapid_doctest_main rapid::solver rapid::sim rapid::io
                                        doctest::doctest nlohmann_json::nlohmann_json)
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
rapid_add_test(test_equilibrium)
rapid_add_test(test_scenarios)
rapid_add_test(test_simulator)
rapid_add_test(test_cli)
rapid_add_test(test_seibr)
rapid_add_test(test_tournament)
rapid_add_test(test_tournament_shards)
rapid_add_test(test_judge)
target_link_libraries(test_judge PRIVATE rapid::corpus)
target_compile_definitions(test_judge PRIVATE RAPID_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/corpus")
rapid_add_test(test_planner_threads)
rapid_add_test(test_ipm)
target_link_libraries(test_ipm PRIVATE rapid::corpus)
target_compile_definitions(test_ipm PRIVATE RAPID_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/corpus")
rapid_add_test(test_ipm_realtime)
target_link_libraries(test_ipm_realtime PRIVATE rapid::corpus Threads::Threads)
target_compile_definitions(test_ipm_realtime PRIVATE RAPID_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/corpus")
target_link_libraries(test_derivatives PRIVATE PkgConfig::IPOPT rapid::corpus)
target_compile_definitions(test_derivatives PRIVATE RAPID_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/corpus")
target_link_libraries(test_certificate PRIVATE PkgConfig::IPOPT)
add_dependencies(test_cli rapid)
add_dependencies(test_tournament rapid)
add_dependencies(test_tournament_shards rapid)

# The store links no solver: its own executable. SQLite directly too, to tamper with files.
find_package(SQLite3 REQUIRED)
add_executable(test_store unit/test_store.cpp)
target_link_libraries(test_store PRIVATE rapid_doctest_main rapid::store doctest::doctest
                                         SQLite::SQLite3 Threads::Threads)
add_test(NAME test_store COMMAND test_store)

# Micro-benchmark of our interior-point solver over corpus problems (not a test): prints JSON.
add_executable(bench_ipm bench/bench_ipm.cpp)
target_link_libraries(bench_ipm PRIVATE rapid::corpus rapid::solver)
target_include_directories(bench_ipm PRIVATE ${PROJECT_SOURCE_DIR}/solver/src)
target_compile_definitions(bench_ipm PRIVATE RAPID_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/corpus")

# Micro-benchmark of the store's hot path (not a test): prints JSON.
add_executable(bench_store bench/bench_store.cpp)
target_link_libraries(bench_store PRIVATE rapid::store)

# Benchmark of the daemon as a client sees it (not a test): starts `rapid serve`, prints JSON
# (docs/bench_server.md). Boost's imported target is local to server/: found again here.
find_package(Boost 1.74 REQUIRED)
add_executable(bench_server bench/bench_server.cpp)
target_link_libraries(bench_server PRIVATE Boost::boost nlohmann_json::nlohmann_json
                                           Threads::Threads)
target_compile_definitions(bench_server PRIVATE RAPID_CLI="$<TARGET_FILE:rapid>")
add_dependencies(bench_server rapid)

# Load, overload and kill -9 recovery of the daemon (docs/load.md); load_smoke is its 10-second
# --check version (correctness properties only, never speed).
add_executable(bench_load bench/bench_load.cpp)
target_link_libraries(bench_load PRIVATE Boost::boost nlohmann_json::nlohmann_json SQLite::SQLite3
                                         Threads::Threads)
target_compile_definitions(bench_load PRIVATE RAPID_CLI="$<TARGET_FILE:rapid>")
add_dependencies(bench_load rapid)
add_test(NAME load_smoke COMMAND bench_load --check --quick --json load_smoke.json)
set_tests_properties(load_smoke PROPERTIES TIMEOUT 240 RUN_SERIAL TRUE)

# The daemon's JSON mapping and worker framing (its internals, hence server/src).
add_executable(test_server_json unit/test_server_json.cpp)
target_link_libraries(test_server_json PRIVATE rapid_doctest_main rapid::server rapid::solver rapid::sim rapid::io
                                               doctest::doctest nlohmann_json::nlohmann_json)
target_include_directories(test_server_json PRIVATE ${PROJECT_SOURCE_DIR}/server/src)
add_test(NAME test_server_json COMMAND test_server_json)

# The daemon's admission control and in-process race host (its internals, hence server/src).
add_executable(test_admission unit/test_admission.cpp)
target_link_libraries(test_admission PRIVATE rapid_doctest_main rapid::server rapid::solver rapid::sim
                                             rapid::io doctest::doctest nlohmann_json::nlohmann_json)
target_include_directories(test_admission PRIVATE ${PROJECT_SOURCE_DIR}/server/src)
add_test(NAME test_admission COMMAND test_admission)

# Integration tests: the real daemon on loopback, driven with curl and the Python client
# (tests/integration/run.sh installs clients/python into a venv of Debian's python3, made with
# --system-site-packages for python3-websocket, in the build directory).
add_test(NAME integration COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/integration/run.sh)
set_tests_properties(integration PROPERTIES
                     ENVIRONMENT "RAPID_BIN=$<TARGET_FILE:rapid>;RAPID_PY_VENV=${CMAKE_BINARY_DIR}/py-venv"
                     TIMEOUT 900)

# The systemd unit (deploy/rapid.service): systemd-analyze verify on it, with the build's binary
# for the install path, and its command line with deploy/rapid.json starts the daemon.
add_test(NAME deploy_unit COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/check_unit.py
                                  $<TARGET_FILE:rapid>)
set_tests_properties(deploy_unit PROPERTIES TIMEOUT 300)

# scripts/sweep.py --slurm on a real one-node Slurm the test starts (munged, slurmctld, slurmd
# from Debian's munge and slurm-wlm, installed by scripts/install_deps.sh --tests): the merged
# JSON of a two-task job array equals the local sweep's. Skipped (77) only when they are absent.
add_test(NAME slurm_sweep COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/slurm/test_slurm_sweep.py
                                  --rapid $<TARGET_FILE:rapid>)
set_tests_properties(slurm_sweep PROPERTIES LABELS slurm SKIP_RETURN_CODE 77 TIMEOUT 180)

# Browser tests of the dashboard: Debian's chromium driven by playwright-core (tests/browser/run.sh
# installs chromium and Node.js with apt and playwright-core with npm ci when missing).
add_test(NAME browser COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/browser/run.sh)
set_tests_properties(browser PROPERTIES ENVIRONMENT "RAPID_BIN=$<TARGET_FILE:rapid>" TIMEOUT 900)

# The C++ client against the real daemon (clients/cpp; its test support in clients/cpp/testing).
add_executable(test_cpp_client unit/test_cpp_client.cpp)
target_link_libraries(test_cpp_client PRIVATE rapid_doctest_main rapid::client doctest::doctest)
target_include_directories(test_cpp_client PRIVATE ${PROJECT_SOURCE_DIR}/clients/cpp)
target_compile_definitions(test_cpp_client PRIVATE RAPID_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                                   RAPID_CLI="$<TARGET_FILE:rapid>")
add_dependencies(test_cpp_client rapid)
add_test(NAME test_cpp_client COMMAND test_cpp_client)
set_tests_properties(test_cpp_client PROPERTIES TIMEOUT 300)

# The hardware adapter: its parts, each safety rule (scripted daemon, simulated drones), and the
# three-drone race end to end with the sim source and sink against the real daemon.
foreach(t test_adapter_parts test_adapter_safety test_adapter_e2e)
  add_executable(${t} unit/${t}.cpp)
  target_link_libraries(${t} PRIVATE rapid_doctest_main rapid::adapter doctest::doctest)
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR}/hardware_adapter
                                          ${PROJECT_SOURCE_DIR}/clients/cpp)
  target_compile_definitions(${t} PRIVATE RAPID_CLI="$<TARGET_FILE:rapid>"
                                          RAPID_ADAPTER="$<TARGET_FILE:rapid_adapter>")
  add_test(NAME ${t} COMMAND ${t})
endforeach()
add_dependencies(test_adapter_e2e rapid rapid_adapter)
set_tests_properties(test_adapter_e2e PROPERTIES TIMEOUT 600)

# The adapter through ROS (roscore, the rospy stand-in for crazyswarm_server, the real daemon).
if(RAPID_ADAPTER_ROS)
  add_executable(test_adapter_ros unit/test_adapter_ros.cpp)
  target_link_libraries(test_adapter_ros PRIVATE rapid_doctest_main doctest::doctest
                                                 nlohmann_json::nlohmann_json)
  target_include_directories(test_adapter_ros PRIVATE ${PROJECT_SOURCE_DIR}/clients/cpp)
  target_compile_definitions(test_adapter_ros PRIVATE
    RAPID_CLI="$<TARGET_FILE:rapid>" RAPID_ADAPTER="$<TARGET_FILE:rapid_adapter>"
    RAPID_STANDIN="${PROJECT_SOURCE_DIR}/hardware_adapter/ros/crazyswarm_standin.py")
  add_dependencies(test_adapter_ros rapid rapid_adapter)
  add_test(NAME test_adapter_ros COMMAND test_adapter_ros)
  set_tests_properties(test_adapter_ros PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()

# The judge of issue 14 (docs/solver_judge.md): records the corpus and runs the reference.
add_executable(rapid_judge judge/judge.cpp)
target_link_libraries(rapid_judge PRIVATE rapid::corpus rapid::solver CLI11::CLI11
                                          nlohmann_json::nlohmann_json)
