# rapid_io: files around the core (track files, race logs, SVG). May use nlohmann-json; no HTTP.
# On rapid::sim too: race logs and tournament JSON write the harness's results, and a track file
# argument may name a built-in track.
add_library(rapid_io
  src/track_files.cpp
  src/svg.cpp
  src/race_log.cpp
  src/tournament_json.cpp
  src/tournament_merge.cpp
  src/options_json.cpp
)
add_library(rapid::io ALIAS rapid_io)
target_include_directories(rapid_io PUBLIC include)
# Public: options_json.hpp gives nlohmann::json (the daemon writes the same planner options).
target_link_libraries(rapid_io PUBLIC rapid::solver rapid::sim nlohmann_json::nlohmann_json)
target_compile_options(rapid_io PRIVATE -Wall -Wextra -Wno-unused-parameter)

# rapid_corpus: the judge's recorded problems (docs/solver_judge.md). It reads and writes the
# solver's internal OcpProblem, so it exposes solver/src: for tests/judge and the tests only.
add_library(rapid_corpus corpus/ocp_corpus.cpp corpus/judge_reference.cpp)
add_library(rapid::corpus ALIAS rapid_corpus)
target_include_directories(rapid_corpus PUBLIC corpus ${PROJECT_SOURCE_DIR}/solver/src)
target_link_libraries(rapid_corpus PUBLIC rapid::io PkgConfig::IPOPT)
target_compile_options(rapid_corpus PRIVATE -Wall -Wextra -Wno-unused-parameter)
