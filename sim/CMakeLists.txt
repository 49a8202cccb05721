# sim/: the harness around the solver (docs/architecture.md). No JSON, HTTP or logging.

# rapid_sim_plant: the simulated drones and mocap (lag, noise, dropouts, latency). Standard library
# only, so the hardware adapter's `sim` source and sink use it without depending on the solver.
add_library(rapid_sim_plant src/plant.cpp)
add_library(rapid::sim_plant ALIAS rapid_sim_plant)
target_include_directories(rapid_sim_plant PUBLIC include)
target_compile_options(rapid_sim_plant PRIVATE -Wall -Wextra -Wno-unused-parameter)

# rapid_sim: the race simulator, tournaments, built-in tracks and race statistics, on the solver.
add_library(rapid_sim
  src/builtin_tracks.cpp
  src/race_plant.cpp
  src/simulator.cpp
  src/stats.cpp
  src/tournament.cpp
)
add_library(rapid::sim ALIAS rapid_sim)
target_include_directories(rapid_sim PUBLIC include)
target_link_libraries(rapid_sim PUBLIC rapid::solver rapid::sim_plant PRIVATE Threads::Threads)
target_compile_options(rapid_sim PRIVATE -Wall -Wextra -Wno-unused-parameter)
