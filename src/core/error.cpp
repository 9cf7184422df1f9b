#include "dishmotion/core/error.hpp"

#include <string>

namespace dishmotion {

int Origin::line(std::string_view part) const {
  if (file.empty()) return 0;
  for (const auto& [p, l] : lines)
    if (p == part && l > 0) return l;
  for (const auto& [p, l] : lines)
    if (p.empty() && l > 0) return l;
  return 1;
}

void Origin::fail(std::string_view part, const std::string& message) const {
  if (file.empty()) throw ConfigError("(built in code): " + message, "(built in code)", 0);
  const int l = line(part);
  throw ConfigError(file + ":" + std::to_string(l) + ": " + message, file, l);
}

void rethrow_for_element(std::size_t index, const Error& e) {
  const std::string msg = "element " + std::to_string(index) + ": " + e.what();
  if (const auto* l = dynamic_cast<const LimitError*>(&e))
    throw LimitError(msg, l->quantity(), l->value(), l->lower(), l->upper());
  if (const auto* c = dynamic_cast<const ConfigError*>(&e)) throw ConfigError(msg, c->source(), c->line());
  if (dynamic_cast<const SingularityError*>(&e)) throw SingularityError(msg);
  if (dynamic_cast<const StoreError*>(&e)) throw StoreError(msg);
  throw InputError(msg);  // every error is one of the kinds above; InputError is the last
}

}  // namespace dishmotion
