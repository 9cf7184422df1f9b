#include "dishmotion/drives/friction.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <set>
#include <sstream>

#include "../core/text_file.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::drives {
namespace {
constexpr double kMm2PerM2 = 1e6;  // ASTM D341 is written for ν in mm²/s
double walther(double nu_m2s) { return std::log10(std::log10(nu_m2s * kMm2PerM2 + 0.7)); }
}  // namespace

ViscosityLaw::ViscosityLaw(double t1, double nu1, double t2, double nu2) {
  for (double v : {t1, nu1, t2, nu2}) require_finite("viscosity law", v);
  if (!(t1 > 0 && t2 > 0 && nu1 > 0 && nu2 > 0) || t1 == t2)
    throw InputError(
        "viscosity law: two points with positive, distinct temperatures and positive viscosities");
  if ((t1 - t2) * (nu1 - nu2) >= 0)
    throw InputError(
        fmt::format("viscosity law: the viscosity must fall as the temperature rises "
                    "({} mm²/s at {} K, {} mm²/s at {} K)",
                    nu1 * kMm2PerM2, t1, nu2 * kMm2PerM2, t2));
  const double w1 = walther(nu1), w2 = walther(nu2), l1 = std::log10(t1), l2 = std::log10(t2);
  B_ = (w1 - w2) / (l2 - l1);
  A_ = w1 + B_ * l1;
}

double ViscosityLaw::viscosity(double temperature) const {
  return (std::pow(10.0, std::pow(10.0, A_ - B_ * std::log10(temperature))) - 0.7) / kMm2PerM2;
}

ViscousFriction at_temperature(const ViscousFriction& f, const FrictionTemperatureModel& m,
                               double temperature) {
  const double ratio = m.viscosity.viscosity(temperature) / m.viscosity.viscosity(f.reference_temperature);
  const double scale = std::pow(ratio, m.viscosity_exponent);
  ViscousFriction out = f;
  out.c1 *= scale;
  out.c2 *= scale;
  out.reference_temperature = temperature;
  return out;
}

FrictionFit fit_friction(const std::vector<FrictionSample>& samples, double kt, double oil_temperature) {
  require_finite("torque constant", kt);
  if (!(kt > 0)) throw InputError(fmt::format("torque constant = {} N·m/A: must be > 0", kt));
  require_finite("oil temperature", oil_temperature);
  if (!(oil_temperature > 0))
    throw InputError(fmt::format("oil temperature = {} K: must be above absolute zero", oil_temperature));
  const int n = static_cast<int>(samples.size());
  if (n < 3) throw InputError(fmt::format("{} friction samples: at least 3 are needed for c0, c1, c2", n));
  std::set<double> distinct;
  Eigen::MatrixXd A(n, 3);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    require_finite("speed", samples[i].speed);
    require_finite("current", samples[i].current);
    const double w = std::abs(samples[i].speed);
    distinct.insert(w);
    A(i, 0) = 1.0;
    A(i, 1) = w;
    A(i, 2) = w * w;
    b[i] = kt * samples[i].current;
  }
  if (distinct.size() < 3)
    throw InputError(
        fmt::format("friction samples at only {} distinct speeds: 3 are needed", distinct.size()));
  // Columns scaled to unit norm for conditioning; QR with column pivoting.
  const Eigen::Vector3d scale = A.colwise().norm().transpose();
  const Eigen::MatrixXd As = A * scale.cwiseInverse().asDiagonal();
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(As);
  const Eigen::Vector3d c = qr.solve(b).cwiseQuotient(scale);
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(As);
  FrictionFit fit;
  fit.friction = ViscousFriction{c[0], c[1], c[2], oil_temperature};
  fit.samples = n;
  const Eigen::VectorXd r = A * c - b;
  fit.rms_residual = std::sqrt(r.squaredNorm() / n);
  fit.max_residual = r.cwiseAbs().maxCoeff();
  const double mean = b.mean();
  const double ss_tot = (b.array() - mean).square().sum();
  fit.r_squared = ss_tot > 0 ? 1.0 - r.squaredNorm() / ss_tot : 1.0;
  fit.condition = svd.singularValues()[0] / svd.singularValues()[2];
  return fit;
}

// The physical range of a friction measurement: any servo motor of a telescope drive.
constexpr double kMaxSpeedRpm = 1e5;
constexpr double kMaxCurrentA = 1e4;

std::vector<FrictionSample> parse_friction_csv(const std::string& text, const std::string& source) {
  dishmotion::detail::check_utf8(text, source);
  std::vector<FrictionSample> out;
  std::istringstream in(text);
  bool header_seen = false;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (const auto h = line.find('#'); h != std::string::npos) line.erase(h);
    for (char& ch : line)
      if (ch == ',' || ch == ';' || ch == '\t' || ch == '\r') ch = ' ';
    std::istringstream f(line);
    std::string a, b, extra;
    if (!(f >> a)) continue;
    if (out.empty() && !header_seen && dishmotion::detail::is_header_word(a)) {
      header_seen = true;  // one header line ("speed_rpm,current_a") before the data
      continue;
    }
    auto fail = [&](const std::string& m) {
      throw ConfigError(fmt::format("{}:{}: {}", source, number, m), source, number);
    };
    if (!(f >> b)) fail("expected two fields: speed_rpm current_a");
    if (f >> extra) fail(fmt::format("unexpected third field '{}'", extra));
    double rpm = 0, amps = 0;
    try {
      std::size_t u1 = 0, u2 = 0;
      rpm = std::stod(a, &u1);
      amps = std::stod(b, &u2);
      if (u1 != a.size() || u2 != b.size()) throw std::invalid_argument(a);
    } catch (const std::exception&) {
      fail(fmt::format("'{}' '{}': speed [rpm] and current [A] must be numbers", a, b));
    }
    if (!std::isfinite(rpm) || !std::isfinite(amps))
      fail(fmt::format("speed {} rpm and current {} A must be finite", a, b));
    // Physical range: any servo motor of a telescope drive.
    if (std::abs(rpm) > kMaxSpeedRpm || std::abs(amps) > kMaxCurrentA)
      fail(fmt::format(
          "speed {} rpm or current {} A is outside the physical range (|speed| <= {} rpm, |current| "
          "<= {} A)",
          rpm, amps, kMaxSpeedRpm, kMaxCurrentA));
    out.push_back({units::rpm_to_rad_s(rpm), amps});
  }
  if (out.empty()) {
    const int last = std::max(number, 1);
    throw ConfigError(fmt::format("{}:{}: no samples (speed_rpm current_a rows)", source, last), source,
                      last);
  }
  return out;
}

std::vector<FrictionSample> read_friction_csv_file(const std::string& path) {
  return parse_friction_csv(dishmotion::detail::read_text_file(path, "friction data"), path);
}

}  // namespace dishmotion::drives
