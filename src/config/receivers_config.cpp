#include "dishmotion/config/receivers_config.hpp"

#include "../core/text_file.hpp"
#include "dishmotion/core/units.hpp"
#include "toml_reader.hpp"

namespace dishmotion::config {

std::vector<subreflector::ReceiverTrack> parse_receivers(std::string_view text, std::string_view source) {
  const std::string src(source);
  const toml::table root = detail::parse_or_throw(text, source);
  detail::TableReader top(root, "", src);
  (void)top.optional_string("source");
  std::vector<subreflector::ReceiverTrack> out;
  int index = 0;
  for (const toml::table* t : top.tables("receiver")) {
    detail::TableReader r(*t, fmt::format("receiver[{}]", ++index), src);
    subreflector::ReceiverTrack rt;
    rt.code = r.string("code");
    rt.feed_position = r.optional_string("feed_position").value_or("");
    rt.description = r.optional_string("description").value_or("");
    const toml::node* fn = r.node("focus");
    rt.focus = r.string("focus");
    if (rt.focus == "secondary") {
      const toml::table& polys = r.table("polynomials_mm");
      detail::TableReader p(polys, r.where("polynomials_mm"), src);
      std::vector<std::string_view> keys;
      for (auto&& [k, v] : polys) keys.push_back(k.str());
      for (std::string_view k : keys) {
        const auto c = p.numbers(k, 5);
        rt.actuators.emplace_back(k);
        rt.polynomials.push_back(subreflector::polynomial_from_mm_per_deg({c[0], c[1], c[2], c[3], c[4]}));
      }
      r.finish({"code", "feed_position", "description", "focus", "polynomials_mm"});
    } else if (rt.focus == "primary") {
      detail::TableReader p(r.table("positions_mm"), r.where("positions_mm"), src);
      for (const char* axis : {"YP", "ZP"}) {
        subreflector::Polynomial c;
        c.c[0] = units::mm_to_m(p.number(axis));
        rt.actuators.emplace_back(axis);
        rt.polynomials.push_back(c);
      }
      p.finish({"YP", "ZP"});
      r.finish({"code", "feed_position", "description", "focus", "positions_mm"});
    } else {
      r.fail_at(*fn, fmt::format("'{}' = \"{}\": must be \"secondary\" or \"primary\"", r.where("focus"),
                                 rt.focus));
    }
    out.push_back(std::move(rt));
  }
  if (out.empty()) top.missing("receiver", "at least one [[receiver]]");
  top.finish({"source", "receiver"});
  return out;
}

std::vector<subreflector::ReceiverTrack> load_receivers_file(const std::string& path) {
  return parse_receivers(dishmotion::detail::read_text_file(path, "receivers file"), path);
}

}  // namespace dishmotion::config
