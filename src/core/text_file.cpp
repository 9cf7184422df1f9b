#include "text_file.hpp"

#include <fmt/format.h>

#include <fstream>
#include <sstream>

#include "dishmotion/core/error.hpp"

namespace dishmotion::detail {

std::string read_text_file(const std::string& path, std::string_view what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(fmt::format("{}: cannot open the {}", path, what), path, 0);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace dishmotion::detail
