#pragma once
/// @file
/// Text for the edges that cannot take UTF-8.
#include <string>
#include <string_view>

namespace dishmotion {

/// UTF-8 as Latin-1 (ISO 8859-1), what Tango 9.3's clients decode strings as (PyTango 9.3 shows "45°" sent
/// as UTF-8 as "45Â°"): every code point below 256 as its byte; the symbols the service's texts use beyond it
/// spelt out (− as -, ≤ ≥ as <= >=, → as ->, … as ..., θ as theta, dashes as -); any other code point, and
/// any malformed byte, as '?'.
std::string to_latin1(std::string_view utf8);

}  // namespace dishmotion
