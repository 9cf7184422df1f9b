#pragma once
/// @file
/// JSON to text for every answer, event and stream message the service sends: bytes that are not UTF-8 (a
/// client's bytes quoted in a reason, a text cut mid-character to fit an event) become U+FFFD instead of
/// an exception (nlohmann's default), so that no answer is lost and no thread dies for a client's bytes.
#include <string>

#include <nlohmann/json.hpp>

namespace dishmotion::service {

inline std::string json_text(const nlohmann::json& j) {
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace dishmotion::service
