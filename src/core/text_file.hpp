#pragma once
// Internal to the library: reading text files and checking text for the line-oriented readers.

#include <string>
#include <string_view>

namespace dishmotion::detail {

/// The whole text of a file, or a ConfigError "<path>:0: cannot open the <what>"; text that is not UTF-8 is a
/// ConfigError at the line of the first bad byte (check_utf8).
std::string read_text_file(const std::string& path, std::string_view what);

/// Throws ConfigError "<source>:<line>: not UTF-8 text (byte 0xNN at column C)" at the first byte sequence
/// that is not UTF-8 (RFC 3629: no overlongs, no surrogates, nothing above U+10FFFF), so that no reader
/// quotes invalid text in a message (which Python, for one, cannot decode).
void check_utf8(std::string_view text, std::string_view source);

/// True for a field that a reader may take as a column header: it starts with a letter and is not a number
/// word that std::stod reads ("nan", "inf", "infinity", any case), which must be refused as data instead.
bool is_header_word(std::string_view field);

}  // namespace dishmotion::detail
