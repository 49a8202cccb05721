#pragma once
// Runs the `rapid` command line (RAPID_CLI) as a user would, through the shell, and reads back
// what it printed: for the tests that drive the CLI.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace rapid::test {

inline std::string slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// `rapid ARGS` (ARGS as shell words); its exit code (-1 if it did not exit), stdout and stderr.
inline int run_cli(const std::string& args, std::string* out, std::string* err) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path();
  const std::string tag = std::to_string(::getpid());
  const fs::path o = dir / ("rapid_cli_out_" + tag), e = dir / ("rapid_cli_err_" + tag);
  const std::string cmd =
      std::string("'") + RAPID_CLI + "' " + args + " >'" + o.string() + "' 2>'" + e.string() + "'";
  const int status = std::system(cmd.c_str());
  *out = slurp(o);
  *err = slurp(e);
  fs::remove(o);
  fs::remove(e);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace rapid::test
