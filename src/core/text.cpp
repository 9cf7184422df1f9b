#include "dishmotion/core/text.hpp"

namespace dishmotion {

std::string to_latin1(std::string_view utf8) {
  std::string out;
  out.reserve(utf8.size());
  for (std::size_t i = 0; i < utf8.size();) {
    const auto c = static_cast<unsigned char>(utf8[i]);
    // The code point and its length (a malformed byte: '?', one byte).
    const int n = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    char32_t cp = n == 1 ? c : n == 2 ? c & 0x1F : n == 3 ? c & 0x0F : c & 0x07;
    bool ok = n > 0 && i + static_cast<std::size_t>(n) <= utf8.size();
    for (int k = 1; ok && k < n; ++k) {
      const auto b = static_cast<unsigned char>(utf8[i + static_cast<std::size_t>(k)]);
      ok = (b & 0xC0) == 0x80;
      cp = (cp << 6) | (b & 0x3F);
    }
    i += ok ? static_cast<std::size_t>(n) : 1;
    if (!ok) {
      out += '?';
    } else if (cp < 0x100) {
      out += static_cast<char>(cp);
    } else {  // beyond Latin-1: the symbols the service's texts use, spelt out
      switch (cp) {
        case U'\u2212': out += '-'; break;      // minus
        case U'\u2264': out += "<="; break;
        case U'\u2265': out += ">="; break;
        case U'\u2192': out += "->"; break;
        case U'\u2026': out += "..."; break;
        case U'\u03b8': out += "theta"; break;
        case U'\u2013': case U'\u2014': out += '-'; break;
        default: out += '?'; break;
      }
    }
  }
  return out;
}

}  // namespace dishmotion
