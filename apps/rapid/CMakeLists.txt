# The `rapid` command line: one binary, one file per subcommand.
add_executable(rapid
  main.cpp
  cmd_tracks.cpp
  cmd_sim.cpp
  cmd_bench.cpp
  cmd_tournament.cpp
  cmd_serve.cpp
  common.cpp
)
target_link_libraries(rapid PRIVATE rapid::solver rapid::sim rapid::io rapid::server CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(rapid PRIVATE -Wall -Wextra -Wno-unused-parameter)
