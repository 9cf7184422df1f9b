#include "output.hpp"

#include <fmt/format.h>

#include <cstdio>

namespace dishmotion::cli {

void print_error(const std::string& message) { fmt::print(stderr, "dishmotion: error: {}\n", message); }

}  // namespace dishmotion::cli
