#include "dishmotion/core/error.hpp"

#include <string>

namespace dishmotion {

void rethrow_for_element(std::size_t index, const Error& e) {
  const std::string msg = "element " + std::to_string(index) + ": " + e.what();
  if (const auto* l = dynamic_cast<const LimitError*>(&e))
    throw LimitError(msg, l->quantity(), l->value(), l->lower(), l->upper());
  if (const auto* c = dynamic_cast<const ConfigError*>(&e)) throw ConfigError(msg, c->source(), c->line());
  if (dynamic_cast<const InputError*>(&e)) throw InputError(msg);
  throw Error(e.kind(), msg);
}

}  // namespace dishmotion
