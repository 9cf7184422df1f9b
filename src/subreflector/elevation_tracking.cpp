#include "dishmotion/subreflector/elevation_tracking.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "../core/text_file.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::subreflector {
namespace {

// The five axes of a laser-tracker file (DISCOS MedicinaAxisPositions.txt) and the library's names for them.
constexpr std::array<std::pair<std::string_view, std::string_view>, 5> kTrackerAxes{
    {{"X", "AX"}, {"Y", "AY"}, {"Z1", "AZ1"}, {"Z2", "AZ2"}, {"Z3", "AZ3"}}};
// Largest admissible coefficient [mm/deg^n]: far beyond any stroke (a 1 m stroke at 90° needs < 1e3).
constexpr double kMaxCoefficient = 1e6;

// The library's name of a file's axis, or empty when the file's name is not one of the five.
std::string_view actuator_name(std::string_view file_name) {
  for (const auto& [file, lib] : kTrackerAxes)
    if (file_name == file) return lib;
  return {};
}

// Least-squares polynomial of degree 4 through (e, v) samples.
Polynomial fit(const std::vector<double>& e, const std::vector<double>& v, double* max_error) {
  const int n = static_cast<int>(e.size());
  Eigen::MatrixXd A(n, 5);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    double p = 1.0;
    for (int k = 0; k < 5; ++k, p *= e[static_cast<std::size_t>(i)]) A(i, k) = p;
    b[i] = v[static_cast<std::size_t>(i)];
  }
  const Eigen::VectorXd c = A.colPivHouseholderQr().solve(b);
  Polynomial out;
  for (int k = 0; k < 5; ++k) out.c[static_cast<std::size_t>(k)] = c[k];
  if (max_error) *max_error = std::max(*max_error, (A * c - b).cwiseAbs().maxCoeff());
  return out;
}

std::vector<double> grid(double e_min, double e_max, int samples) {
  require_within("elevation", e_min, Range{0.0, units::kPi / 2}, units::Quantity::kAngle, "range");
  require_within("elevation", e_max, Range{0.0, units::kPi / 2}, units::Quantity::kAngle, "range");
  constexpr int kMaxSamples = 100000;  // a fit of degree 4 gains nothing from more
  if (!(e_max > e_min) || samples < 6 || samples > kMaxSamples)
    throw InputError(fmt::format("polynomial conversion: needs e_min < e_max and 6 to {} samples ({} given)",
                                 kMaxSamples, samples));
  std::vector<double> e;
  for (int i = 0; i < samples; ++i) e.push_back(e_min + (e_max - e_min) * i / (samples - 1));
  return e;
}

}  // namespace

Polynomial polynomial_from_mm_per_deg(const std::array<double, 5>& c) {
  Polynomial p;
  for (std::size_t k = 0; k < 5; ++k)
    p.c[k] = units::mm_to_m(c[k]) * std::pow(1.0 / units::kRadianPerDegree, static_cast<double>(k));
  return p;
}

std::array<double, 5> polynomial_to_mm_per_deg(const Polynomial& p) {
  std::array<double, 5> c{};
  for (std::size_t k = 0; k < 5; ++k)
    c[k] = units::m_to_mm(p.c[k]) * std::pow(units::kRadianPerDegree, static_cast<double>(k));
  return c;
}

std::array<double, 5> polynomial_to_display(const Polynomial& p, units::Quantity q) {
  std::array<double, 5> c{};
  for (std::size_t k = 0; k < 5; ++k)
    c[k] = units::to_display(q, p.c[k]) * std::pow(units::kRadianPerDegree, static_cast<double>(k));
  return c;
}

bool PivotFit::per_axis_agree() const {
  if (!theta_x || !theta_y) return false;
  const double u = std::hypot(theta_x->uncertainty(), theta_y->uncertainty());
  return std::abs(theta_x->distance - theta_y->distance) <= 3.0 * u;
}

std::vector<ReceiverTrack> parse_laser_tracker(std::string_view text, std::string_view source) {
  const std::string src(source);
  dishmotion::detail::check_utf8(text, source);
  std::vector<ReceiverTrack> out;
  std::istringstream in{std::string(text)};
  std::string line;
  int number = 0, header_line = 0;
  auto fail_at = [&](int at, const std::string& m) {
    throw ConfigError(fmt::format("{}:{}: {}", src, at, m), src, at);
  };
  auto fail = [&](const std::string& m) { fail_at(number, m); };
  // Every feed position must give all five axes: checked when the next one starts and at the end.
  auto complete = [&] {
    if (out.empty()) return;
    for (const auto& [file, lib] : kTrackerAxes)
      if (std::find(out.back().actuators.begin(), out.back().actuators.end(), lib) ==
          out.back().actuators.end())
        fail_at(header_line,
                fmt::format("feed position {} has no polynomial for {} (each needs X, Y, Z1, Z2, Z3)",
                            out.back().code, file));
  };
  while (std::getline(in, line)) {
    ++number;
    line.erase(std::remove(line.begin(), line.end(), '\r'), line.end());
    std::string s;
    for (char ch : line)
      if (ch != ' ' && ch != '\t') s += ch;
    if (s.empty()) continue;
    const auto eq = s.find('=');
    if (eq == std::string::npos) {
      // A feed-position header such as "P0" or "P3a".
      if (s.size() > 8 || !std::isalnum(static_cast<unsigned char>(s[0])))
        fail(fmt::format("'{}': expected a feed position (P0) or 'AXIS = polynomial'", line));
      complete();
      ReceiverTrack r;
      r.code = r.feed_position = s;
      out.push_back(r);
      header_line = number;
      continue;
    }
    if (out.empty()) fail("a polynomial before any feed position line");
    const std::string axis = s.substr(0, eq);
    const std::string_view name = actuator_name(axis);
    if (name.empty())
      fail(fmt::format("'{}' is not an axis of a laser-tracker file (X, Y, Z1, Z2, Z3, upper case)", axis));
    std::string poly = s.substr(eq + 1);
    // Degree sign (UTF-8 ° is C2 B0) and decimal commas.
    for (std::string::size_type p; (p = poly.find("\xC2\xB0")) != std::string::npos;) poly.erase(p, 2);
    std::replace(poly.begin(), poly.end(), ',', '.');
    std::array<double, 5> c{};
    std::array<bool, 5> given{};
    std::size_t i = 0;
    if (poly.empty()) fail(fmt::format("{}: empty polynomial", axis));
    while (i < poly.size()) {
      double sign = 1.0;
      if (poly[i] == '+' || poly[i] == '-') sign = poly[i++] == '-' ? -1.0 : 1.0;
      std::size_t used = 0;
      double coef = 0;
      try {
        coef = std::stod(poly.substr(i), &used);
      } catch (const std::exception&) {
        fail(fmt::format("{}: cannot read a coefficient at '{}'", axis, poly.substr(i)));
      }
      if (poly[i] == '+' || poly[i] == '-') fail(fmt::format("{}: two signs in a row", axis));
      if (!std::isfinite(coef) || std::abs(coef) > kMaxCoefficient)
        fail(fmt::format("{}: coefficient '{}' is not a finite number within ±{:g}", axis,
                         poly.substr(i, used), kMaxCoefficient));
      i += used;
      int degree = 0;
      if (poly.compare(i, 3, "*El") == 0) {
        i += 3;
        degree = 1;
        if (i < poly.size() && poly[i] == '^') {
          ++i;
          if (i >= poly.size() || !std::isdigit(static_cast<unsigned char>(poly[i])))
            fail(fmt::format("{}: a power must be a digit", axis));
          degree = poly[i++] - '0';
        }
      }
      if (i < poly.size() && poly[i] != '+' && poly[i] != '-')
        fail(fmt::format("{}: unexpected '{}' in the polynomial", axis, poly.substr(i)));
      if (degree > 4) fail(fmt::format("{}: degree {} above 4", axis, degree));
      if (given[static_cast<std::size_t>(degree)])
        fail(fmt::format("{}: two terms of degree {} (each power of El may appear once)", axis, degree));
      given[static_cast<std::size_t>(degree)] = true;
      c[static_cast<std::size_t>(degree)] = sign * coef;
    }
    ReceiverTrack& r = out.back();
    if (std::find(r.actuators.begin(), r.actuators.end(), name) != r.actuators.end())
      fail(fmt::format("{}: given twice for {}", axis, r.code));
    r.actuators.emplace_back(name);
    r.polynomials.push_back(polynomial_from_mm_per_deg(c));
  }
  if (out.empty())
    fail_at(std::max(number, 1), "no feed positions (a line such as 'P0' before its polynomials)");
  complete();
  return out;
}

std::vector<ReceiverTrack> load_laser_tracker_file(const std::string& path) {
  return parse_laser_tracker(dishmotion::detail::read_text_file(path, "laser-tracker file"), path);
}

std::string format_laser_tracker(const std::vector<ReceiverTrack>& tracks) {
  std::string out;
  for (const ReceiverTrack& t : tracks) {
    if (t.focus != "secondary") continue;
    out += (t.feed_position.empty() ? t.code : t.feed_position) + "\n";
    for (std::size_t a = 0; a < t.actuators.size(); ++a) {
      std::string name = t.actuators[a];
      if (name.size() > 1 && name[0] == 'A') name.erase(0, 1);  // AZ1 → Z1, AX → X
      const auto c = polynomial_to_mm_per_deg(t.polynomials[a]);
      std::string line = name + " =";
      for (int k = 4; k >= 0; --k) {
        const double v = c[static_cast<std::size_t>(k)];
        std::string num = fmt::format("{:.17g}", std::abs(v));
        std::replace(num.begin(), num.end(), '.', ',');
        line += k == 4 ? (v < 0 ? " -" : " ") : (v < 0 ? " - " : " + ");
        line += num;
        if (k >= 2) line += fmt::format("*El\xC2\xB0^{}", k);
        if (k == 1) line += "*El\xC2\xB0";
      }
      out += line + "\n";
    }
    out += "\n";
  }
  return out;
}

ActuatorVector readings_at(const Subreflector& s, const ReceiverTrack& t, double e) {
  require_within("el", e, Range{0.0, units::kPi / 2}, units::Quantity::kAngle, "range");
  const auto& names = s.actuator_names();
  ActuatorVector a(s.axis_count());
  for (int i = 0; i < a.size(); ++i) {
    const auto it = std::find(t.actuators.begin(), t.actuators.end(), names[static_cast<std::size_t>(i)]);
    if (it == t.actuators.end())
      throw InputError(
          fmt::format("receiver {} has no polynomial for {}", t.code, names[static_cast<std::size_t>(i)]));
    a[i] = t.polynomials[static_cast<std::size_t>(it - t.actuators.begin())](e);
  }
  s.check_readings(a);
  return a;
}

PosePolynomials to_pose_polynomials(const Subreflector& s, Model model, const ReceiverTrack& t, double e_min,
                                    double e_max, int samples) {
  const auto e = grid(e_min, e_max, samples);
  std::array<std::vector<double>, 5> v;
  Pose guess;
  for (double el : e) {
    const ForwardSolution sol = s.forward(readings_at(s, t, el), model, guess);
    if (!sol.converged) {
      PosePolynomials failed;
      failed.converged = false;
      failed.failed_elevation = el;
      return failed;
    }
    guess = sol.pose;
    for (int k = 0; k < 5; ++k) v[static_cast<std::size_t>(k)].push_back(sol.pose[static_cast<Dof>(k)]);
  }
  PosePolynomials out;
  for (std::size_t k = 0; k < 5; ++k)
    out.pose[k] = fit(e, v[k], k < 3 ? &out.position_fit_error : &out.angle_fit_error);
  return out;
}

ReceiverTrack to_actuator_polynomials(const Subreflector& s, Model model, const PosePolynomials& p,
                                      const std::string& code, double e_min, double e_max, double* fit_error,
                                      int samples) {
  const auto e = grid(e_min, e_max, samples);
  const int n = s.axis_count();
  std::vector<std::vector<double>> v(static_cast<std::size_t>(n));
  for (double el : e) {
    Pose pose;
    for (int k = 0; k < 5; ++k) pose[static_cast<Dof>(k)] = p.pose[static_cast<std::size_t>(k)](el);
    const ActuatorVector a = s.inverse(pose, model);
    for (int i = 0; i < n; ++i) v[static_cast<std::size_t>(i)].push_back(a[i]);
  }
  ReceiverTrack t;
  t.code = code;
  t.actuators = s.actuator_names();
  double err = 0.0;
  for (int i = 0; i < n; ++i) t.polynomials.push_back(fit(e, v[static_cast<std::size_t>(i)], &err));
  if (fit_error) *fit_error = err;
  return t;
}

PivotFit fit_pivot_distance(const Subreflector& s, Model model, const std::vector<ReceiverTrack>& tracks,
                            double e) {
  if (tracks.size() < 2)
    throw InputError(
        fmt::format("the pivot distance needs at least two receivers ({} given)", tracks.size()));
  PivotFit fit;
  fit.receivers = static_cast<int>(tracks.size());
  std::vector<Pose> poses;
  Pose mean;
  for (const auto& t : tracks) {
    const ForwardSolution sol = s.forward(readings_at(s, t, e), model);
    if (!sol.converged) {
      fit.converged = false;
      fit.failed_receiver = t.code;
      return fit;
    }
    poses.push_back(sol.pose);
    for (int k = 0; k < 5; ++k)
      mean[static_cast<Dof>(k)] += sol.pose[static_cast<Dof>(k)] / static_cast<double>(tracks.size());
  }
  // Δx = −D·Δθy, Δy = D·Δθx. Jointly: D = Σ(−Δx·Δθy + Δy·Δθx) / Σ(Δθy² + Δθx²); per axis, each alone.
  double num_x = 0, den_x = 0, num_y = 0, den_y = 0;
  for (const Pose& p : poses) {
    const double dx = p.x - mean.x, dy = p.y - mean.y, dtx = p.theta_x - mean.theta_x,
                 dty = p.theta_y - mean.theta_y;
    num_x += dy * dtx, den_x += dtx * dtx;
    num_y += -dx * dty, den_y += dty * dty;
  }
  if (!(den_x + den_y > 0)) throw InputError("the receivers do not differ in tilt: no pivot distance");
  const double n = static_cast<double>(poses.size());
  // rms misfit of Δy − D·Δθx (about x) and of Δx + D·Δθy (about y) over the receivers.
  auto ss_x = [&](double D) {
    double ss = 0;
    for (const Pose& p : poses) ss += std::pow((p.y - mean.y) - D * (p.theta_x - mean.theta_x), 2);
    return ss;
  };
  auto ss_y = [&](double D) {
    double ss = 0;
    for (const Pose& p : poses) ss += std::pow((p.x - mean.x) + D * (p.theta_y - mean.theta_y), 2);
    return ss;
  };
  const double D = (num_x + num_y) / (den_x + den_y);
  fit.joint = {D, std::sqrt((ss_x(D) + ss_y(D)) / (2.0 * n))};
  // A tilt spread below 1e-12 rad rms carries no information about D.
  constexpr double kMinTiltSpread = 1e-24;
  fit.joint.tilt_spread = std::sqrt((den_x + den_y) / (2.0 * n));
  if (den_x / n > kMinTiltSpread)
    fit.theta_x = PivotAxisFit{num_x / den_x, std::sqrt(ss_x(num_x / den_x) / n), std::sqrt(den_x / n)};
  if (den_y / n > kMinTiltSpread)
    fit.theta_y = PivotAxisFit{num_y / den_y, std::sqrt(ss_y(num_y / den_y) / n), std::sqrt(den_y / n)};
  return fit;
}

}  // namespace dishmotion::subreflector
