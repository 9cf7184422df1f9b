#include "dishmotion/subreflector/subreflector.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/subreflector/pivot.hpp"

namespace dishmotion::subreflector {
namespace {

[[noreturn]] void invalid(const SubreflectorDescription& d, std::string_view part, const std::string& what) {
  d.mechanism.origin.fail(part, fmt::format("subreflector '{}': {}", d.name, what));
}

}  // namespace

std::string_view model_name(Model m) { return m == Model::kLinear ? "linear" : "exact"; }

Subreflector::Subreflector(SubreflectorDescription description)
    : d_(std::move(description)), exact_(d_.mechanism) {
  const auto& names = exact_.actuator_names();
  if (d_.actuators.size() != names.size())
    invalid(d_, "",
            fmt::format("{} actuators described, the mechanism has {}", d_.actuators.size(), names.size()));
  for (std::size_t i = 0; i < names.size(); ++i) {
    const Actuator& a = d_.actuators[i];
    if (a.name != names[i])
      invalid(d_, "",
              fmt::format("actuator {} is '{}' but the mechanism's is '{}'", i + 1, a.name, names[i]));
    if (!(std::isfinite(a.stroke.lower) && std::isfinite(a.stroke.upper) && a.stroke.lower <= a.stroke.upper))
      invalid(d_, "actuator:" + a.name,
              fmt::format("actuator '{}': stroke limit [{}, {}] mm is not an interval", a.name,
                          units::m_to_mm(a.stroke.lower), units::m_to_mm(a.stroke.upper)));
    if (!std::isfinite(a.home) || !a.stroke.contains(a.home))
      invalid(d_, "actuator:" + a.name,
              fmt::format("actuator '{}': home reading {} mm is outside its stroke limit [{}, {}] mm", a.name,
                          units::m_to_mm(a.home), units::m_to_mm(a.stroke.lower),
                          units::m_to_mm(a.stroke.upper)));
  }
  for (Dof dof : exact_.dofs()) {
    const Range& r = d_.pose_limits[static_cast<int>(dof)];
    if (!(std::isfinite(r.lower) && std::isfinite(r.upper) && r.lower <= r.upper))
      invalid(d_, "virtual_axes", fmt::format("virtual axis '{}': limit is not an interval", dof_name(dof)));
  }
  // Physical sense of the pivots (spec subreflector.md §5): the primary focus lies in front of the mirror,
  // the vertex-room feed circle beyond it.
  if (!(d_.focus_distance > 0 && d_.focus_distance < 1e5))
    invalid(d_, "pivots",
            fmt::format("focus distance {} mm must lie in (0, 1e8) mm", units::m_to_mm(d_.focus_distance)));
  if (!(d_.vertex_circle_distance > 0 && d_.vertex_circle_distance < 1e5))
    invalid(d_, "pivots",
            fmt::format("vertex-circle distance {} mm must lie in (0, 1e8) mm",
                        units::m_to_mm(d_.vertex_circle_distance)));
  for (int i = 0; i < 6; ++i) {
    const double e = i < 3 ? kLengthAllowance : kAngleAllowance;
    const Range& r = d_.pose_limits[static_cast<std::size_t>(i)];
    pose_checked_[static_cast<std::size_t>(i)] = Range{r.lower - e, r.upper + e};
  }
  for (std::size_t i = 0; i < d_.actuators.size() && i < stroke_checked_.size(); ++i)
    stroke_checked_[i] = Range{d_.actuators[i].stroke.lower - kLengthAllowance,
                               d_.actuators[i].stroke.upper + kLengthAllowance};
  if (d_.linear) {
    if (!(d_.linear->triangle_height > 0) || !(std::abs(d_.linear->y_inclination) < units::kPi / 2))
      invalid(d_, "linear_model",
              fmt::format("triangle height {} mm must be > 0 and the y inclination {} deg within (-90, 90)",
                          units::m_to_mm(d_.linear->triangle_height),
                          units::rad_to_deg(d_.linear->y_inclination)));
    if (exact_.axis_count() != 5 || exact_.description().free_rotations[2])
      invalid(d_, "linear_model",
              "the report's linear model applies to a five-axis mechanism (x, y, z, θx, θy) only");
    linear_.emplace(*d_.linear);
  }
}

const LinearModel& Subreflector::linear() const {
  if (!linear_) invalid(d_, "", "this configuration has no linear model ([linear_model] section)");
  return *linear_;
}

Pose Subreflector::resolve(const Pose& request, PivotChoice pivot, Model model) const {
  if (pivot == PivotChoice::kOrigin) return request;
  if (model == Model::kLinear) return report_rotate_about_focus(request, d_.focus_distance);
  return rotate_about(request, focus());
}

void Subreflector::check_pose(const Pose& pose) const {
  // Fast path: one pass without branches; the messages only when something fails.
  const double v[6] = {pose.x, pose.y, pose.z, pose.theta_x, pose.theta_y, pose.theta_z};
  const auto& free_rot = exact_.description().free_rotations;
  bool ok = true;
  for (int i = 0; i < 6; ++i) ok &= std::isfinite(v[i]);
  for (int i = 0; i < 3; ++i) ok &= free_rot[static_cast<std::size_t>(i)] || v[3 + i] == 0.0;
  for (Dof dof : exact_.dofs())
    ok &= pose_checked_[static_cast<std::size_t>(dof)].contains(v[static_cast<int>(dof)]);
  if (ok) [[likely]]
    return;
  for (int i = 0; i < 6; ++i) require_finite(dof_name(static_cast<Dof>(i)), pose[static_cast<Dof>(i)]);
  const auto& free = exact_.description().free_rotations;
  const Dof rot[3] = {Dof::kThetaX, Dof::kThetaY, Dof::kThetaZ};
  for (int i = 0; i < 3; ++i)
    if (!free[i] && pose[rot[i]] != 0.0)
      throw InputError(fmt::format("{} = {} deg: the mechanism '{}' has no {} axis", dof_name(rot[i]),
                                   units::rad_to_deg(pose[rot[i]]), d_.mechanism.name, dof_name(rot[i])));
  for (Dof dof : exact_.dofs())
    if (!pose_checked_[static_cast<std::size_t>(dof)].contains(
            pose[dof]))  // beyond the allowance: the limit itself
      require_within(dof_name(dof), pose[dof], d_.pose_limits[static_cast<int>(dof)],
                     is_angle(dof) ? units::Quantity::kAngle : units::Quantity::kLength,
                     "virtual-axis limit");
}

void Subreflector::check_readings(const ActuatorVector& readings) const {
  if (readings.size() != axis_count())
    throw InputError(
        fmt::format("'{}' has {} actuators, {} readings were given", d_.name, axis_count(), readings.size()));
  bool ok = true;
  for (int i = 0; i < readings.size(); ++i)
    ok &= stroke_checked_[static_cast<std::size_t>(i)].contains(readings[i]);
  if (ok) [[likely]]
    return;
  for (int i = 0; i < readings.size(); ++i)
    if (!stroke_checked_[static_cast<std::size_t>(i)].contains(readings[i]))
      require_within(d_.actuators[i].name, readings[i], d_.actuators[i].stroke, units::Quantity::kLength,
                     "stroke limit");
}

std::string Subreflector::assumptions(Model m) const {
  if (m == Model::kLinear)
    return "linear model (report §3.2-3.3): superposition, tan θ = θ, Z actuators parallel to z";
  const auto& d = exact_.description();
  std::string guides;
  for (const auto& g : d.guides) guides += std::string(guides.empty() ? "" : ", ") + "xyz"[g.axis];
  return fmt::format("exact model: {} stages, {} legs of fixed pivots{}, R = Rx(θx)·Ry(θy)·Rz(θz){}",
                     d.stages.size(), d.legs.size(),
                     guides.empty() ? std::string() : fmt::format(", guides hold {}", guides),
                     d.free_rotations[2] ? "" : " with θz = 0");
}

ActuatorVector Subreflector::readings_from_strokes(const ActuatorVector& strokes) const {
  ActuatorVector a = strokes;
  for (int i = 0; i < a.size(); ++i) a[i] += d_.actuators[i].home;
  return a;
}

ActuatorVector Subreflector::strokes_from_readings(const ActuatorVector& readings) const {
  ActuatorVector s = readings;
  for (int i = 0; i < s.size(); ++i) s[i] -= d_.actuators[i].home;
  return s;
}

ActuatorVector Subreflector::inverse(const Pose& pose, Model model) const {
  check_pose(pose);
  const ActuatorVector strokes = model == Model::kLinear ? linear().strokes(pose) : exact_.strokes(pose);
  const ActuatorVector readings = readings_from_strokes(strokes);
  check_readings(readings);
  return readings;
}

void Subreflector::inverse_many(const double* poses, std::size_t count, double* readings, Model model,
                                std::size_t first_index) const {
  const auto n = static_cast<std::size_t>(axis_count());
  const auto& dofs = exact_.dofs();
  // Element i again through inverse(), which throws its precise error, named for the element.
  auto fail = [&](std::size_t i) {
    Pose p;
    for (std::size_t k = 0; k < n; ++k) p[dofs[k]] = poses[i * n + k];
    try {
      (void)inverse(p, model);
    } catch (const Error& e) {
      rethrow_for_element(first_index + i, e);
    }
  };
  constexpr std::size_t kBlock = 256;
  for (std::size_t b = 0; b < count; b += kBlock) {
    const double* in = poses + b * n;
    double* out = readings + b * n;
    // Up to the first pose outside its limits (or a NaN); the poses before it are done first, so that the
    // error is the first element's in order, as a serial loop of inverse() would give.
    std::size_t m = std::min(kBlock, count - b), bad = m;
    for (std::size_t i = 0; i < m && bad == m; ++i)
      for (std::size_t k = 0; k < n; ++k)
        if (!pose_checked_[static_cast<std::size_t>(dofs[k])].contains(in[i * n + k])) bad = i;
    m = bad;
    if (model == Model::kExact) {
      exact_.strokes_many(in, m, out);
    } else {
      for (std::size_t i = 0; i < m; ++i) {
        Pose p;
        for (std::size_t k = 0; k < n; ++k) p[dofs[k]] = in[i * n + k];
        const ActuatorVector a = linear().strokes(p);
        for (std::size_t k = 0; k < n; ++k) out[i * n + k] = a[static_cast<int>(k)];
      }
    }
    for (std::size_t i = 0; i < m; ++i) {
      bool ok = true;
      for (std::size_t k = 0; k < n; ++k) {
        double& r = out[i * n + k];
        r += d_.actuators[k].home;
        ok &= stroke_checked_[k].contains(r);
      }
      if (!ok) fail(b + i);
    }
    if (bad < std::min(kBlock, count - b)) fail(b + bad);
  }
}

ForwardSolution Subreflector::forward(const ActuatorVector& readings, Model model, const Pose& initial,
                                      const SolverOptions& options) const {
  check_readings(readings);
  const ActuatorVector strokes = strokes_from_readings(readings);
  ForwardSolution out;
  if (model == Model::kLinear) {
    out.pose = linear().pose(strokes);
    out.converged = true;
  } else {
    out = exact_.solve(strokes, initial, options);
  }
  if (out.converged) check_pose(out.pose);
  return out;
}

}  // namespace dishmotion::subreflector
