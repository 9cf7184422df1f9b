#include "output.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

namespace dishmotion::cli {

void print_error(const std::string& message) { fmt::print(stderr, "dishmotion: error: {}\n", message); }

void run_gnuplot(const std::string& dir, const std::string& name, const std::string& script) {
  {
    std::ofstream f(std::filesystem::path(dir) / name);
    if (!(f << script)) throw InputError(fmt::format("cannot write {}/{}", dir, name));
  }
  if (std::system(fmt::format("cd '{}' && gnuplot '{}'", dir, name).c_str()) != 0)
    throw InputError(
        fmt::format("gnuplot failed on {}/{} (is gnuplot installed? scripts/setup.sh installs "
                    "gnuplot-nox)",
                    dir, name));
}

}  // namespace dishmotion::cli
