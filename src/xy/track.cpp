#include "dishmotion/xy/track.hpp"

#include <fmt/format.h>

#include <cmath>
#include <sstream>

#include "../core/text_file.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::xy {
namespace {

double seconds_between(const sky::UtcInstant& a, const sky::UtcInstant& b) {
  return ((b.jd1 - a.jd1) + (b.jd2 - a.jd2)) * units::kSecondsPerDay;
}

// Axis angles, lengths and flags at one direction; false when there is no solution.
bool fill(const XyMount& mount, TrackSample& s, XyPoint& p) {
  const auto& d = mount.description();
  if (s.elevation < d.elevation_limit || s.elevation < 0.0) s.flags |= kBelowElevationLimit;
  const PointStatus st = mount.evaluate(std::sin(s.azimuth), std::cos(s.azimuth), std::sin(s.elevation),
                                        std::cos(s.elevation), true, p);
  if (st != PointStatus::kOk) {
    s.flags |= kNoSolution;
    return false;
  }
  s.alpha = p.alpha;
  s.beta = p.beta;
  s.x = p.x;
  s.y = p.y;
  s.keyhole_distance = p.keyhole_distance;
  if (p.keyhole_distance < d.keyhole_warning) s.flags |= kNearKeyhole;
  if (!d.x_stroke.contains(p.x) || !d.y_stroke.contains(p.y)) s.flags |= kStrokeExceeded;
  return true;
}

void flag_speed(const XyMount& mount, TrackSample& s) {
  const auto& d = mount.description();
  if (std::abs(s.xdot) > d.max_speed_x || std::abs(s.ydot) > d.max_speed_y) s.flags |= kSpeedExceeded;
}

void check_span(double duration, double step) {
  require_finite("duration", duration);
  require_finite("step", step);
  if (!(duration >= 0)) throw InputError(fmt::format("duration = {} s: must be >= 0", duration));
  if (!(step > 0)) throw InputError(fmt::format("step = {} s: must be > 0", step));
  (void)checked_count("track samples", duration / step + 1, 10'000'000,
                      "the duration over the step, plus one");
}

}  // namespace

std::string flag_names(unsigned flags) {
  std::string out;
  const std::pair<unsigned, const char*> names[] = {{kBelowElevationLimit, "below_elevation_limit"},
                                                    {kStrokeExceeded, "stroke_exceeded"},
                                                    {kSpeedExceeded, "speed_exceeded"},
                                                    {kNearKeyhole, "near_keyhole"},
                                                    {kNoSolution, "no_solution"}};
  for (const auto& [bit, name] : names) {
    if (!(flags & bit)) continue;
    if (!out.empty()) out += '|';
    out += name;
  }
  return out;
}

Track track_source(const XyMount& mount, sky::Observer& observer, const sky::Source& source,
                   const sky::UtcInstant& start, double duration, double step) {
  check_span(duration, step);
  sky::check_source(source);
  const auto& d = mount.description();
  const double phi = observer.site().latitude;
  // The Earth's angular velocity in (East, North, Up); a fixed direction turns as ṅ = −Ω × n.
  const double wN = kEarthRotationRate * std::cos(phi), wU = kEarthRotationRate * std::sin(phi);
  const int n = static_cast<int>(std::floor(duration / step + 1e-9)) + 1;
  Track track;
  track.samples.reserve(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    TrackSample s;
    s.utc = sky::add_seconds(start, k * step);
    const sky::Observed o = observer.observe(source, s.utc);
    track.dubious_year = track.dubious_year || o.dubious_year;
    s.azimuth = o.azimuth;
    s.elevation = o.elevation;
    XyPoint p;
    if (fill(mount, s, p)) {
      const double cE = std::cos(s.elevation);
      const double nE = cE * std::sin(s.azimuth), nN = cE * std::cos(s.azimuth), nU = std::sin(s.elevation);
      // ṅ = −Ω × n with Ω = (0, wN, wU).
      const double dE = -(wN * nU - wU * nN), dN = -(wU * nE), dU = -(-wN * nE);
      const bool ew = d.orientation == Orientation::kEastWest;
      const double n1 = ew ? nN : nE, d1 = ew ? dN : dE, d2 = ew ? dE : dN;
      const double cb2 = n1 * n1 + nU * nU, cb = std::sqrt(cb2);
      const double alpha_dot = d.alpha_sign * (nU * d1 - n1 * dU) / cb2;
      const double beta_dot = d.beta_sign * d2 / cb;
      s.xdot = p.dx_dalpha * alpha_dot;
      s.ydot = p.dy_dbeta * beta_dot;
      flag_speed(mount, s);
    }
    track.flags |= s.flags;
    track.samples.push_back(s);
  }
  return track;
}

std::vector<AzElRow> parse_azel_track(std::string_view text, std::string_view source) {
  dishmotion::detail::check_utf8(text, source);
  std::vector<AzElRow> rows;
  bool header_seen = false;
  std::istringstream in{std::string(text)};
  std::string line;
  int number = 0;
  const std::string src(source);
  auto fail = [&](const std::string& msg) -> void {
    throw ConfigError(fmt::format("{}:{}: {}", src, number, msg), src, number);
  };
  while (std::getline(in, line)) {
    ++number;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
    for (char& c : line)
      if (c == ',' || c == '\t' || c == '\r') c = ' ';
    std::istringstream fields(line);
    std::string t, a, e, extra;
    if (!(fields >> t)) continue;  // blank
    if (rows.empty() && !header_seen && dishmotion::detail::is_header_word(t)) {
      header_seen = true;  // one header line ("time az_deg el_deg") before the data
      continue;
    }
    if (!(fields >> a >> e)) fail("expected three fields: time az_deg el_deg");
    if (fields >> extra) fail(fmt::format("unexpected fourth field '{}'", extra));
    AzElRow r;
    r.line = number;
    try {
      r.utc = sky::parse_utc(t);
    } catch (const Error& ex) {
      fail(ex.what());
    }
    std::size_t used = 0;
    double az = 0, el = 0;
    try {
      az = std::stod(a, &used);
      if (used != a.size()) throw std::invalid_argument(a);
      el = std::stod(e, &used);
      if (used != e.size()) throw std::invalid_argument(e);
    } catch (const std::exception&) {
      fail(fmt::format("'{}' '{}': azimuth and elevation must be numbers in degrees", a, e));
    }
    if (!std::isfinite(az) || !std::isfinite(el)) fail("azimuth and elevation must be finite");
    if (az < -360 || az > 720) fail(fmt::format("azimuth {} deg is outside [-360, 720] deg", az));
    if (el < -90 || el > 90) fail(fmt::format("elevation {} deg is outside [-90, 90] deg", el));
    r.azimuth = units::deg_to_rad(az);
    r.elevation = units::deg_to_rad(el);
    if (!rows.empty() && !(seconds_between(rows.back().utc, r.utc) > 0))
      fail(fmt::format("time {} does not follow the previous row's", t));
    rows.push_back(r);
  }
  if (rows.empty()) {
    const int last = std::max(number, 1);
    throw ConfigError(fmt::format("{}:{}: no rows (time az_deg el_deg)", src, last), src, last);
  }
  return rows;
}

std::vector<AzElRow> read_azel_track_file(const std::string& path) {
  return parse_azel_track(dishmotion::detail::read_text_file(path, "track file"), path);
}

Track track_azel(const XyMount& mount, const std::vector<AzElRow>& rows) {
  Track track;
  for (const AzElRow& r : rows) {
    TrackSample s;
    s.utc = r.utc;
    s.azimuth = r.azimuth;
    s.elevation = r.elevation;
    XyPoint p;
    fill(mount, s, p);
    track.samples.push_back(s);
  }
  auto& v = track.samples;
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (v.size() < 2 || (v[k].flags & kNoSolution)) continue;
    const std::size_t a = k == 0 ? 0 : k - 1, b = k + 1 == v.size() ? k : k + 1;
    if ((v[a].flags | v[b].flags) & kNoSolution) continue;
    const double dt = seconds_between(v[a].utc, v[b].utc);
    v[k].xdot = (v[b].x - v[a].x) / dt;
    v[k].ydot = (v[b].y - v[a].y) / dt;
    flag_speed(mount, v[k]);
  }
  for (const auto& s : v) track.flags |= s.flags;
  return track;
}

}  // namespace dishmotion::xy
