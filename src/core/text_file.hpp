#pragma once
// Internal to the library: the whole text of a file, or a ConfigError "<path>: cannot open the <what>".

#include <string>
#include <string_view>

namespace dishmotion::detail {

std::string read_text_file(const std::string& path, std::string_view what);

}  // namespace dishmotion::detail
