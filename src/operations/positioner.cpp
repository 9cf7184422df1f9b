#include "dishmotion/operations/positioner.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"

namespace dishmotion::operations {

Positioner::Positioner(PositionerDescription d, subreflector::Subreflector s,
                       std::vector<subreflector::ReceiverTrack> r, drives::DriveSet drives)
    : d_(std::move(d)), s_(std::move(s)), r_(std::move(r)), drives_(std::move(drives)) {
  if (!d_.has_focus_change)
    d_.origin.fail("",
                   fmt::format("positioner '{}': a subreflector positioner needs a [focus_change]", d_.name));
  for (const std::string& n : s_->actuator_names()) {
    const int i = find_axis(n);
    if (i < 0)
      d_.origin.fail("",
                     fmt::format("positioner '{}': no axis for the subreflector actuator {}", d_.name, n));
    sub_axes_.push_back(i);
  }
  yp_ = find_axis("YP"), zp_ = find_axis("ZP"), ay_ = find_axis("AY");
  if (yp_ < 0 || zp_ < 0 || ay_ < 0)
    d_.origin.fail("",
                   fmt::format("positioner '{}': the focus change needs the axes AY, YP and ZP", d_.name));
  for (const Axis& a : d_.axes) (void)drive_of(a);
  auto check_park = [&](const std::vector<std::pair<std::string, double>>& park) {
    for (const auto& [name, v] : park) {
      const int i = find_axis(name);
      if (i < 0)
        d_.origin.fail("focus_change", fmt::format("positioner: park position for an unknown axis {}", name));
      if (!d_.axes[static_cast<std::size_t>(i)].stroke.contains(v))
        d_.origin.fail(
            "focus_change",
            fmt::format("positioner: park position {} = {} mm is outside its stroke [{}, {}] mm", name,
                        units::m_to_mm(v), units::m_to_mm(d_.axes[static_cast<std::size_t>(i)].stroke.lower),
                        units::m_to_mm(d_.axes[static_cast<std::size_t>(i)].stroke.upper)));
    }
  };
  check_park(d_.focus_change.subreflector_park);
  check_park(d_.focus_change.receiver_park);
  for (const auto& [name, v] : d_.focus_change.subreflector_park)
    if (name == "AY" && v < d_.focus_change.ay_clear)
      d_.origin.fail("focus_change",
                     fmt::format("positioner: the mirror's primary-focus park AY = {} mm is not clear "
                                 "of the receivers (ay_clear_mm = {})",
                                 units::m_to_mm(v), units::m_to_mm(d_.focus_change.ay_clear)));
  for (const auto& [name, v] : d_.focus_change.receiver_park)
    if (name == "ZP" && v < d_.focus_change.zp_retracted)
      d_.origin.fail("focus_change",
                     fmt::format("positioner: the receivers' park ZP = {} mm is below the retracted "
                                 "height (zp_retracted_mm = {})",
                                 units::m_to_mm(v), units::m_to_mm(d_.focus_change.zp_retracted)));
  for (const auto& rec : r_)
    for (const std::string& n : rec.actuators)
      if (find_axis(n) < 0)
        d_.origin.fail("",
                       fmt::format("receiver {}: no axis {} in the positioner '{}'", rec.code, n, d_.name));
}

Positioner::Positioner(PositionerDescription d, xy::XyMount mount, drives::DriveSet drives)
    : d_(std::move(d)), xy_(std::move(mount)), drives_(std::move(drives)) {
  if (d_.axes.size() != 2 || d_.axes[0].name != "X" || d_.axes[1].name != "Y")
    d_.origin.fail(
        "", fmt::format("positioner '{}': an XY mount has exactly the axes X and Y, in that order", d_.name));
  if (d_.has_focus_change)
    d_.origin.fail("focus_change", fmt::format("positioner '{}': an XY mount has no focus change", d_.name));
  const xy::XyMountDescription& m = xy_->description();
  const Range strokes[2] = {m.x_stroke, m.y_stroke};
  const double speeds[2] = {m.max_speed_x, m.max_speed_y};
  for (std::size_t i = 0; i < 2; ++i) {
    const Axis& a = d_.axes[i];
    constexpr double kSlack = 1e-9;  // [m]: the two files' mm and inch figures round differently
    if (!(a.stroke.lower >= strokes[i].lower - kSlack && a.stroke.upper <= strokes[i].upper + kSlack))
      d_.origin.fail("axis:" + a.name,
                     fmt::format("axis {}: stroke [{}, {}] mm is not within the mount's [{}, {}] mm", a.name,
                                 units::m_to_mm(a.stroke.lower), units::m_to_mm(a.stroke.upper),
                                 units::m_to_mm(strokes[i].lower), units::m_to_mm(strokes[i].upper)));
    if (!(a.limits.velocity <= speeds[i] * (1 + 1e-12)))
      d_.origin.fail("axis:" + a.name,
                     fmt::format("axis {}: speed {} mm/s is above the mount's {} mm/s", a.name,
                                 units::m_to_mm(a.limits.velocity), units::m_to_mm(speeds[i])));
    (void)drive_of(a);
  }
}

const subreflector::Subreflector& Positioner::subreflector() const {
  if (!s_) throw InputError(fmt::format("positioner '{}' is an XY mount: it has no subreflector", d_.name));
  return *s_;
}

int Positioner::find_axis(const std::string& name) const {
  for (std::size_t i = 0; i < d_.axes.size(); ++i)
    if (d_.axes[i].name == name) return static_cast<int>(i);
  return -1;
}

int Positioner::axis_index(const std::string& name) const {
  const int i = find_axis(name);
  if (i >= 0) return i;
  std::vector<std::string> names;
  for (const Axis& a : d_.axes) names.push_back(a.name);
  throw InputError(fmt::format("no axis '{}' (the positioner has {})", name, fmt::join(names, ", ")));
}

const subreflector::ReceiverTrack& Positioner::receiver(const std::string& code) const {
  std::vector<std::string> codes;
  for (const auto& r : r_) {
    if (r.code == code || (!r.feed_position.empty() && r.feed_position == code)) return r;
    codes.push_back(r.code);
  }
  throw InputError(fmt::format("no receiver '{}' (known: {})", code, fmt::join(codes, ", ")));
}

const drives::DriveActuator& Positioner::drive_of(const Axis& a) const {
  if (const drives::DriveActuator* da = drives_.find_if_any(a.drive)) return *da;
  d_.origin.fail("axis:" + a.name, fmt::format("axis {}: no drive '{}' in the drives '{}' (it has {})",
                                               a.name, a.drive, drives_.name, drives_.names()));
}

void Positioner::check(const AxisPositions& p) const {
  if (p.size() != d_.axes.size())
    throw InputError(fmt::format("{} positions for {} axes", p.size(), d_.axes.size()));
  for (std::size_t i = 0; i < p.size(); ++i)
    require_within(d_.axes[i].name, p[i], d_.axes[i].stroke, units::Quantity::kLength, "stroke limit");
}

AxisPositions Positioner::rest_at_secondary() const {
  AxisPositions p(d_.axes.size(), 0.0);
  if (xy_) {
    const xy::XyPoint z = xy_->inverse(0.0, units::kPi / 2);
    p = {z.x, z.y};
    check(p);
    return p;
  }
  const subreflector::ActuatorVector home =
      s_->readings_from_strokes(subreflector::ActuatorVector::Zero(s_->axis_count()));
  for (int i = 0; i < s_->axis_count(); ++i)
    p[static_cast<std::size_t>(sub_axes_[static_cast<std::size_t>(i)])] = home[i];
  for (const auto& [name, v] : d_.focus_change.receiver_park)
    p[static_cast<std::size_t>(axis_index(name))] = v;
  check(p);
  return p;
}

AxisPositions Positioner::positions_for(const subreflector::ReceiverTrack& r, double el) const {
  if (!s_) throw InputError(fmt::format("positioner '{}' is an XY mount: it has no receivers", d_.name));
  AxisPositions p(d_.axes.size(), 0.0);
  if (r.focus == "primary") {
    for (const auto& [name, v] : d_.focus_change.subreflector_park)
      p[static_cast<std::size_t>(axis_index(name))] = v;
    require_within("el", el, Range{0.0, units::kPi / 2}, units::Quantity::kAngle, "range");
    for (std::size_t k = 0; k < r.actuators.size(); ++k)
      p[static_cast<std::size_t>(axis_index(r.actuators[k]))] = r.polynomials[k](el);
  } else {
    const subreflector::ActuatorVector a = subreflector::readings_at(*s_, r, el);
    for (int i = 0; i < s_->axis_count(); ++i)
      p[static_cast<std::size_t>(sub_axes_[static_cast<std::size_t>(i)])] = a[i];
    for (const auto& [name, v] : d_.focus_change.receiver_park)
      p[static_cast<std::size_t>(axis_index(name))] = v;
  }
  check(p);
  return p;
}

bool Positioner::at_primary(const AxisPositions& p) const {
  return zp_ >= 0 && p[static_cast<std::size_t>(zp_)] < d_.focus_change.zp_retracted;
}

}  // namespace dishmotion::operations
