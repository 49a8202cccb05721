# rapid_solver: the pure numeric core (planning only: the simulator and tournaments are in sim/).
# Links Eigen and Ipopt only: no JSON, HTTP, logging or files.
add_library(rapid_solver
  src/error.cpp
  src/spline.cpp
  src/track.cpp
  src/dynamics.cpp
  src/agent.cpp
  src/options.cpp
  src/ocp_problem.cpp
  src/ocp_tnlp.cpp
  src/kkt_error.cpp
  src/ipm/ipm_linear.cpp
  src/ipm/ipm_solver.cpp
  src/ipopt_runner.cpp
  src/solve_runner.cpp
  src/solver_comparison.cpp
  src/fallback.cpp
  src/rapid_planner.cpp
  src/reactive_planner.cpp
  src/seibr_planner.cpp
  src/certificate.cpp
  src/equilibrium_selection.cpp
  src/planner.cpp
)
add_library(rapid::solver ALIAS rapid_solver)
target_include_directories(rapid_solver PUBLIC include PRIVATE src)
target_link_libraries(rapid_solver PUBLIC Eigen3::Eigen PRIVATE PkgConfig::IPOPT Threads::Threads)
target_compile_options(rapid_solver PRIVATE -Wall -Wextra -Wno-unused-parameter)
