#include "dishmotion/operations/safety.hpp"

#include <fmt/format.h>

#include <cmath>

#include "dishmotion/core/units.hpp"

namespace dishmotion::operations {

SafetyRules::SafetyRules(const Positioner& p) : p_(&p), n_(static_cast<int>(p.axes().size())) {
  if (p.description().has_focus_change) {
    zp_ = p.find_axis("ZP");
    ay_ = p.find_axis("AY");
  }
  yp_ = p.find_axis("YP");
  if (p.has_subreflector())
    for (int k = 0; k < p.subreflector().axis_count(); ++k) still_when_down_ |= 1U << p.subreflector_axis(k);
  if (yp_ >= 0) still_when_down_ |= 1U << yp_;
}

SafetyVerdict SafetyRules::set_point(const double* x) const {
  for (int i = 0; i < n_; ++i) {
    const Range& r = p_->axes()[static_cast<std::size_t>(i)].stroke;
    if (!(x[i] >= r.lower && x[i] <= r.upper))  // NaN fails too
      return {SafetyRule::kStroke, i, x[i], x[i] < r.lower ? r.lower : r.upper};
  }
  if (zp_ >= 0 && ay_ >= 0) {
    const FocusChangeRules& fc = p_->description().focus_change;
    if (x[zp_] < fc.zp_retracted && x[ay_] < fc.ay_clear)
      return {SafetyRule::kInterlockZone, ay_, x[ay_], fc.ay_clear};
  }
  return {};
}

SafetyVerdict SafetyRules::step(const double* from, const double* to) const {
  // Strokes: `to` within each, or no farther beyond it than `from` was (the way back from beyond).
  for (int i = 0; i < n_; ++i) {
    const Range& r = p_->axes()[static_cast<std::size_t>(i)].stroke;
    if (to[i] >= r.lower && to[i] <= r.upper) continue;
    const bool back = to[i] < r.lower ? from[i] <= to[i] : from[i] >= to[i];  // NaN: false
    if (!back) return {SafetyRule::kStroke, i, to[i], to[i] < r.lower ? r.lower : r.upper};
  }
  if (zp_ < 0) return {};
  const FocusChangeRules& fc = p_->description().focus_change;
  // The zone: `to` outside it, or `from` inside it and `to` no deeper (neither ZP nor AY lower).
  if (ay_ >= 0) {
    auto inside = [&](const double* x) { return x[zp_] < fc.zp_retracted && x[ay_] < fc.ay_clear; };
    if (inside(to) && !(inside(from) && to[zp_] >= from[zp_] && to[ay_] >= from[ay_]))
      return {SafetyRule::kInterlockZone, ay_, to[ay_], fc.ay_clear};
  }
  // Nothing of the mirror or YP moves while the receivers are down at either end.
  if (from[zp_] < fc.zp_retracted || to[zp_] < fc.zp_retracted)
    for (int i = 0; i < n_; ++i)
      if ((still_when_down_ >> i) & 1U && std::abs(to[i] - from[i]) > kStill)
        return {SafetyRule::kInterlockMove, i, to[i], from[i]};
  return {};
}

SafetyVerdict SafetyRules::cruise(int axis, double distance, double duration, double limit) {
  const double v = std::abs(distance) / duration;
  if (v <= limit) return {};  // NaN fails
  return {SafetyRule::kSpeed, axis, v, limit};
}

SafetyVerdict SafetyRules::follow(int axis, double distance, double duration, double limit) {
  const double v = std::abs(distance) / duration;
  if (v < limit) return {};  // NaN fails
  return {SafetyRule::kSpeed, axis, v, limit};
}

SafetyVerdict SafetyRules::actual(const double* x) const {
  if (zp_ < 0 || ay_ < 0) return {};
  const FocusChangeRules& fc = p_->description().focus_change;
  const double zl = fc.zp_retracted - fc.interlock_tolerance, al = fc.ay_clear - fc.interlock_tolerance;
  if (x[zp_] < zl && x[ay_] < al) return {SafetyRule::kInterlockActual, ay_, x[ay_], al};
  return {};
}

void SafetyRules::describe(const SafetyVerdict& v, char* out, std::size_t n) const {
  if (n == 0) return;
  const auto mm = units::m_to_mm;
  const std::string_view name =
      v.axis >= 0 && v.axis < n_ ? std::string_view(p_->axes()[static_cast<std::size_t>(v.axis)].name) : "";
  const FocusChangeRules& fc = p_->description().focus_change;
  fmt::format_to_n_result<char*> r{out, 0};
  switch (v.rule) {
    case SafetyRule::kNone:
      r = fmt::format_to_n(out, n - 1, "safe");
      break;
    case SafetyRule::kStroke: {
      const Range& s = p_->axes()[static_cast<std::size_t>(v.axis)].stroke;
      // To the µm, or to the nm where that would print the limit itself (never a value that looks within).
      const int digits = std::abs(mm(v.value) - mm(v.limit)) < 5e-4 ? 6 : 3;
      r = fmt::format_to_n(out, n - 1, "{} = {:.{}f} mm is outside its stroke [{:.3f} mm, {:.3f} mm]", name,
                           mm(v.value), digits, mm(s.lower), mm(s.upper));
      break;
    }
    case SafetyRule::kInterlockZone:
      r = fmt::format_to_n(out, n - 1,
                           "interlock: ZP below its retracted height {:.3f} mm with AY = {:.3f} mm below its "
                           "clearance {:.3f} mm",
                           mm(fc.zp_retracted), mm(v.value), mm(v.limit));
      break;
    case SafetyRule::kInterlockActual:
      r = fmt::format_to_n(out, n - 1,
                           "interlock: the actual positions are in the zone: ZP below {:.3f} mm with AY = {:.3f} "
                           "mm below {:.3f} mm (the heights {:.3f} mm and {:.3f} mm less the tolerance {:.3f} mm)",
                           mm(fc.zp_retracted - fc.interlock_tolerance), mm(v.value), mm(v.limit),
                           mm(fc.zp_retracted), mm(fc.ay_clear), mm(fc.interlock_tolerance));
      break;
    case SafetyRule::kSpeed:
      r = fmt::format_to_n(out, n - 1, "{} would move at {:.4f} mm/s, above its limit {:.4f} mm/s", name,
                           mm(v.value), mm(v.limit));
      break;
    case SafetyRule::kInterlockMove:
      r = fmt::format_to_n(out, n - 1,
                           "interlock: {} would move ({:.4f} mm) while the receivers are down (ZP below "
                           "{:.3f} mm): the subreflector and YP move only while they are up",
                           name, mm(v.value - v.limit), mm(fc.zp_retracted));
      break;
  }
  *r.out = '\0';
}

std::string SafetyRules::describe(const SafetyVerdict& v) const {
  char t[256];
  describe(v, t, sizeof t);
  return t;
}

}  // namespace dishmotion::operations
