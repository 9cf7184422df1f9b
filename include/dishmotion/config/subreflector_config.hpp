#pragma once
/// @file
/// Reading a subreflector configuration (TOML, unit-named keys: `_mm`, `_deg`) into a SubreflectorDescription
/// in SI units. The format is documented in docs/configuration.md and by presets/medicina-subreflector.toml.
///
/// Strict: a syntax error, a missing key, an unknown key (a key with the wrong unit among them), a value of
/// the wrong type, NaN or infinity, is a ConfigError whose message starts "<source>:<line>:".

#include <string>
#include <string_view>

#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::config {

/// Parses a configuration from its text; `source` names it in messages (a path, or "preset:medicina").
subreflector::SubreflectorDescription parse_subreflector(std::string_view toml_text, std::string_view source);

/// Reads and parses a configuration file. Throws ConfigError if it cannot be read.
subreflector::SubreflectorDescription load_subreflector_file(const std::string& path);

}  // namespace dishmotion::config
