#include "text_file.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>

#include "dishmotion/core/error.hpp"

namespace dishmotion::detail {

std::string read_text_file(const std::string& path, std::string_view what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(fmt::format("{}:0: cannot open the {}", path, what), path, 0);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  check_utf8(text, path);
  return text;
}

void check_utf8(std::string_view s, std::string_view source) {
  int line = 1;
  std::size_t line_start = 0;
  for (std::size_t i = 0; i < s.size();) {
    const auto b = static_cast<unsigned char>(s[i]);
    if (b < 0x80) {
      if (b == '\n') ++line, line_start = i + 1;
      ++i;
      continue;
    }
    int n = 0;
    unsigned lo = 0x80, hi = 0xBF;  // allowed range of the second byte
    if (b >= 0xC2 && b <= 0xDF)
      n = 1;
    else if (b == 0xE0)
      n = 2, lo = 0xA0;
    else if (b >= 0xE1 && b <= 0xEC)
      n = 2;
    else if (b == 0xED)
      n = 2, hi = 0x9F;  // no UTF-16 surrogates
    else if (b >= 0xEE && b <= 0xEF)
      n = 2;
    else if (b == 0xF0)
      n = 3, lo = 0x90;
    else if (b >= 0xF1 && b <= 0xF3)
      n = 3;
    else if (b == 0xF4)
      n = 3, hi = 0x8F;  // nothing above U+10FFFF
    bool ok = n > 0;
    for (int k = 1; ok && k <= n; ++k) {
      if (i + static_cast<std::size_t>(k) >= s.size()) {
        ok = false;
        break;
      }
      const auto c = static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]);
      ok = k == 1 ? (c >= lo && c <= hi) : (c >= 0x80 && c <= 0xBF);
    }
    if (!ok) {
      const std::string src(source);
      throw ConfigError(
          fmt::format("{}:{}: not UTF-8 text (byte 0x{:02X} at column {})", src, line, b, i - line_start + 1),
          src, line);
    }
    i += static_cast<std::size_t>(n) + 1;
  }
}

bool is_header_word(std::string_view f) {
  if (f.empty() || !std::isalpha(static_cast<unsigned char>(f[0]))) return false;
  std::string low(f);
  std::transform(low.begin(), low.end(), low.begin(), [](unsigned char c) { return std::tolower(c); });
  return !(low.starts_with("nan") || low == "inf" || low == "infinity");
}

}  // namespace dishmotion::detail
