// `dishmotion xy ...`: thin fronts on dishmotion::xy and dishmotion::sky. Inches and degrees at this edge,
// converted through dishmotion/core/units.hpp; SI below.

#include <fmt/format.h>
#include <fmt/os.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "dishmotion/config/xy_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/xy/sky_map.hpp"
#include "dishmotion/xy/track.hpp"
#include "output.hpp"

namespace dishmotion::cli {
namespace {

using nlohmann::ordered_json;
using units::deg_to_rad;
using units::m_to_in;
using units::rad_to_deg;
using xy::PointStatus;
using xy::XyMount;
using xy::XyPoint;

// Partials with respect to degrees of sky: [m/rad] → [in/deg], [rad/rad] = [deg/deg].
double in_per_deg(double m_per_rad) { return m_to_in(m_per_rad) * units::kRadianPerDegree; }

XyMount load_mount(const std::string& config) {
  if (config.empty()) return presets::rpa_xy_mount();
  return XyMount(config::load_xy_mount_file(config));
}

void add_mount_option(CLI::App* c, std::string& config) {
  c->add_option("--config", config, "XY mount configuration (TOML; default: the built-in RPA preset)")
      ->check(CLI::ExistingFile);
}

const char* status_name(PointStatus s) {
  switch (s) {
    case PointStatus::kOk:
      return "ok";
    case PointStatus::kKeyhole:
      return "keyhole";
    case PointStatus::kOutsideAxisX:
      return "outside_x_axis";
    case PointStatus::kOutsideAxisY:
      return "outside_y_axis";
  }
  return "?";
}

ordered_json point_json(const XyPoint& p) {
  ordered_json j;
  j["alpha_deg"] = rad_to_deg(p.alpha);
  j["beta_deg"] = rad_to_deg(p.beta);
  j["x_m"] = p.x;
  j["y_m"] = p.y;
  j["x_in"] = m_to_in(p.x);
  j["y_in"] = m_to_in(p.y);
  j["dalpha_daz_deg_per_deg"] = p.dalpha_dA;
  j["dalpha_del_deg_per_deg"] = p.dalpha_dE;
  j["dbeta_daz_deg_per_deg"] = p.dbeta_dA;
  j["dbeta_del_deg_per_deg"] = p.dbeta_dE;
  j["dx_daz_in_per_deg"] = in_per_deg(p.dx_dA);
  j["dx_del_in_per_deg"] = in_per_deg(p.dx_dE);
  j["dy_daz_in_per_deg"] = in_per_deg(p.dy_dA);
  j["dy_del_in_per_deg"] = in_per_deg(p.dy_dE);
  j["keyhole_distance_deg"] = rad_to_deg(p.keyhole_distance);
  return j;
}

// ---- inverse / forward
// --------------------------------------------------------------------------------------
int run_inverse(const std::string& config, double az_deg, double el_deg, bool json) {
  const XyMount m = load_mount(config);
  const XyPoint p = m.inverse(deg_to_rad(az_deg), deg_to_rad(el_deg));
  m.check_strokes(p.x, p.y);
  if (json) {
    fmt::print("{}\n", point_json(p).dump(2));
    return kOk;
  }
  fmt::print("{} ({}): az = {} deg, el = {} deg\n", m.description().name,
             m.description().orientation == xy::Orientation::kEastWest ? "XYEW" : "XYNS", az_deg, el_deg);
  fmt::print("  alpha {:>14.9f} deg      beta {:>14.9f} deg\n", rad_to_deg(p.alpha), rad_to_deg(p.beta));
  fmt::print("  x     {:>14.9f} in       y    {:>14.9f} in\n", m_to_in(p.x), m_to_in(p.y));
  fmt::print(
      "  dalpha/daz {:>12.6f}  dalpha/del {:>12.6f}  dbeta/daz {:>12.6f}  dbeta/del {:>12.6f}  [deg/deg]\n",
      p.dalpha_dA, p.dalpha_dE, p.dbeta_dA, p.dbeta_dE);
  fmt::print(
      "  dx/daz     {:>12.6f}  dx/del     {:>12.6f}  dy/daz    {:>12.6f}  dy/del    {:>12.6f}  [in/deg]\n",
      in_per_deg(p.dx_dA), in_per_deg(p.dx_dE), in_per_deg(p.dy_dA), in_per_deg(p.dy_dE));
  fmt::print("  nearest keyhole {:.6f} deg away\n", rad_to_deg(p.keyhole_distance));
  return kOk;
}

int run_forward(const std::string& config, std::optional<double> x_in, std::optional<double> y_in,
                std::optional<double> x_m, std::optional<double> y_m, bool json) {
  if (x_in.has_value() == x_m.has_value() || y_in.has_value() == y_m.has_value())
    throw InputError("give x as --x-in or --x-m and y as --y-in or --y-m (one of each)");
  const double x = x_in ? units::in_to_m(*x_in) : *x_m, y = y_in ? units::in_to_m(*y_in) : *y_m;
  const XyMount m = load_mount(config);
  m.check_strokes(x, y);
  const XyMount::Sky s = m.forward(x, y);
  if (json) {
    ordered_json j;
    j["az_deg"] = rad_to_deg(s.azimuth);
    j["el_deg"] = rad_to_deg(s.elevation);
    fmt::print("{}\n", j.dump(2));
  } else {
    fmt::print("{}: x = {} in, y = {} in\n  az {:>14.9f} deg\n  el {:>14.9f} deg\n", m.description().name,
               m_to_in(x), m_to_in(y), rad_to_deg(s.azimuth), rad_to_deg(s.elevation));
  }
  return kOk;
}

// ---- map
// ----------------------------------------------------------------------------------------------------
constexpr const char* kMapHeader =
    "az_deg,el_deg,status,alpha_deg,beta_deg,x_in,y_in,dalpha_daz_deg_per_deg,dalpha_del_deg_per_deg,"
    "dbeta_daz_deg_per_deg,dbeta_del_deg_per_deg,dx_daz_in_per_deg,dx_del_in_per_deg,dy_daz_in_per_deg,"
    "dy_del_in_per_deg,dalpha_dx_deg_per_in,dbeta_dy_deg_per_in,keyhole_distance_deg,within_strokes";

// Writes the grid as CSV (empty fields where there is no solution); returns counts by status.
std::array<long, 4> write_map_csv(const XyMount& m, const xy::SkyGrid& g, std::FILE* out) {
  std::array<long, 4> counts{};
  fmt::print(out, "{}\n", kMapHeader);
  const auto& d = m.description();
  xy::for_each_direction(m, g, true, [&](double A, double E, PointStatus st, const XyPoint& p) {
    ++counts[static_cast<std::size_t>(st)];
    if (st != PointStatus::kOk) {
      fmt::print(out, "{:.6g},{:.6g},{},,,,,,,,,,,,,,,,0\n", rad_to_deg(A), rad_to_deg(E), status_name(st));
      return;
    }
    const bool within = d.x_stroke.contains(p.x) && d.y_stroke.contains(p.y);
    fmt::print(out,
               "{:.6g},{:.6g},ok,{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}"
               ",{:.9g},"
               "{:.9g},{:.9g},{:.9g},{}\n",
               rad_to_deg(A), rad_to_deg(E), rad_to_deg(p.alpha), rad_to_deg(p.beta), m_to_in(p.x),
               m_to_in(p.y), p.dalpha_dA, p.dalpha_dE, p.dbeta_dA, p.dbeta_dE, in_per_deg(p.dx_dA),
               in_per_deg(p.dx_dE), in_per_deg(p.dy_dA), in_per_deg(p.dy_dE), 1.0 / in_per_deg(p.dx_dalpha),
               1.0 / in_per_deg(p.dy_dbeta), rad_to_deg(p.keyhole_distance), within ? 1 : 0);
  });
  return counts;
}

void print_map_summary(const XyMount& m, const xy::SkyGrid& g, const std::array<long, 4>& counts) {
  const auto& d = m.description();
  xy::SkyGrid above = g;
  above.el_min = std::max(g.el_min, d.elevation_limit);
  const xy::ReachableSky reach = xy::reachable_sky(m, g);
  fmt::print("{}: {} × {} directions every {} deg in azimuth, {} deg in elevation\n", d.name, g.az_count(),
             g.el_count(), rad_to_deg(g.az_step), rad_to_deg(g.el_step));
  fmt::print("  solutions {}, keyholes {}, beyond the x triangle {}, beyond the y triangle {}\n", counts[0],
             counts[1], counts[2], counts[3]);
  fmt::print("  reachable within the strokes: {:.1f} % of the sky above {} deg; all of it above {} deg\n",
             100 * reach.fraction, rad_to_deg(g.el_min), rad_to_deg(reach.full_coverage_elevation));
  for (double spec_arcsec : {60.0, 10.0}) {
    const xy::EncoderRequirement r = xy::encoder_resolution(m, spec_arcsec * units::kRadianPerArcsec, above);
    fmt::print(
        "  encoder resolution for {} arcsec per count above {} deg: x {:.3g} in (set at az {:.0f}, el "
        "{:.0f}), "
        "y {:.3g} in (az {:.0f}, el {:.0f})\n",
        spec_arcsec, rad_to_deg(above.el_min), m_to_in(r.x_resolution), rad_to_deg(r.x_worst_azimuth),
        rad_to_deg(r.x_worst_elevation), m_to_in(r.y_resolution), rad_to_deg(r.y_worst_azimuth),
        rad_to_deg(r.y_worst_elevation));
  }
}

int run_map(const std::string& config, double step_deg, const std::string& csv) {
  const XyMount m = load_mount(config);
  require_finite("--step-deg", step_deg);
  const xy::SkyGrid g{deg_to_rad(step_deg), deg_to_rad(step_deg), 0.0, units::kPi / 2};
  std::array<long, 4> counts{};
  if (!csv.empty()) {
    std::FILE* f = std::fopen(csv.c_str(), "w");
    if (!f) throw InputError(fmt::format("{}: cannot write", csv));
    counts = write_map_csv(m, g, f);
    std::fclose(f);
  } else {
    xy::check_grid(g);
    xy::for_each_direction(m, g, false, [&](double, double, PointStatus st, const XyPoint&) {
      ++counts[static_cast<std::size_t>(st)];
    });
  }
  print_map_summary(m, g, counts);
  if (!csv.empty()) fmt::print("  map written to {}\n", csv);
  return kOk;
}

// ---- figures
// ------------------------------------------------------------------------------------------------
// The data of the figures: the sky map, the same grid for gnuplot's pm3d (one block per elevation, NaN where
// there is no solution), and figure 3's curves.
void write_sky_map_csv(const XyMount& m, const xy::SkyGrid& g, const std::filesystem::path& file) {
  std::FILE* f = std::fopen(file.c_str(), "w");
  if (!f) throw InputError(fmt::format("{}: cannot write", file.string()));
  write_map_csv(m, g, f);
  std::fclose(f);
}

void write_sky_grid_dat(const XyMount& m, const xy::SkyGrid& g, const std::filesystem::path& file) {
  std::ofstream f(file);
  f << "# az_deg el_deg x_in y_in dx_daz_in_per_deg dx_del_in_per_deg dy_daz_in_per_deg dy_del_in_per_deg "
       "within_strokes\n";
  const auto& d = m.description();
  double last_el = -1;
  xy::for_each_direction(m, g, false, [&](double A, double E, PointStatus st, const XyPoint& p) {
    if (E != last_el && last_el >= 0) f << '\n';
    last_el = E;
    f << rad_to_deg(A) << ' ' << rad_to_deg(E) << ' ';
    if (st != PointStatus::kOk) {
      f << "NaN NaN NaN NaN NaN NaN 0\n";
      return;
    }
    f << m_to_in(p.x) << ' ' << m_to_in(p.y) << ' ' << in_per_deg(p.dx_dA) << ' ' << in_per_deg(p.dx_dE)
      << ' ' << in_per_deg(p.dy_dA) << ' ' << in_per_deg(p.dy_dE) << ' '
      << (d.x_stroke.contains(p.x) && d.y_stroke.contains(p.y) ? 1 : 0) << '\n';
  });
}

void write_axis_rates_csv(const XyMount& m, const std::filesystem::path& file) {
  std::ofstream f(file);
  f << "axis,length_in,angle_deg,dangle_dlength_deg_per_in\n";
  for (const xy::ActuatorTriangle* t : {&m.x_axis(), &m.y_axis()})
    for (const xy::AxisRateSample& s : xy::axis_rate_curve(*t))
      f << t->name() << ',' << m_to_in(s.length) << ',' << rad_to_deg(s.angle) << ','
        << rad_to_deg(s.angle_per_length) * units::kMetrePerInch << '\n';
}

std::string figures_script(const XyMount& m);

int run_figures(const std::string& config, const std::string& dir) {
  const XyMount m = load_mount(config);
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  const xy::SkyGrid g{deg_to_rad(1.0), deg_to_rad(0.5), 0.0, units::kPi / 2};
  write_sky_map_csv(m, g, fs::path(dir) / "sky_map.csv");
  write_sky_grid_dat(m, g, fs::path(dir) / "sky_grid.dat");
  write_axis_rates_csv(m, fs::path(dir) / "axis_rates.csv");
  run_gnuplot(dir, "figures.gp", figures_script(m));
  fmt::print(
      "wrote {0}/fig2_actuator_lengths.png, fig3_sky_angle_per_length.png, "
      "fig4_actuator_speed_per_sky_rate.png, reachable_sky.png, with their data sky_map.csv, sky_grid.dat, "
      "axis_rates.csv and the script figures.gp\n",
      dir);
  return kOk;
}

// The gnuplot script of the four figures (memo figs. 2-4 and the reachable sky).
std::string figures_script(const XyMount& m) {
  const auto& d = m.description();
  return fmt::format(
      R"(# Generated by dishmotion xy figures; data in sky_grid.dat (= sky_map.csv) and axis_rates.csv.
set terminal pngcairo size 1400,600 font 'DejaVu Sans,11'
set xlabel 'azimuth A [deg]'
set ylabel 'elevation E [deg]'
set xrange [0:360]
set yrange [0:90]
set xtics 45
set pm3d map corners2color c1
set palette rgb 33,13,10
set output 'fig2_actuator_lengths.png'
set multiplot layout 1,2 title '{0}: actuator lengths over the sky (memo fig. 2); white: beyond the triangles'
set title 'x (lower axis, α) [in]'
splot 'sky_grid.dat' using 1:2:3 with pm3d notitle
set title 'y (upper axis, β) [in]'
splot 'sky_grid.dat' using 1:2:4 with pm3d notitle
unset multiplot

set terminal pngcairo size 1400,1000 font 'DejaVu Sans,11'
set output 'fig4_actuator_speed_per_sky_rate.png'
set cbrange [-1:1]
set palette defined (-1 'blue', 0 'white', 1 'red')
set multiplot layout 2,2 title "{0}: actuator speed per sky rate [in/deg] (memo fig. 4)\ncolour scale clipped at ±1 in/deg; singular at the keyholes A = 90°, 270°, E → 0; grey: beyond the triangles"
set object 1 rectangle from graph 0,0 to graph 1,1 behind fillcolor rgb '#c8c8c8' fillstyle solid noborder
set title '∂x/∂A'
splot 'sky_grid.dat' using 1:2:5 with pm3d notitle
set title '∂x/∂E'
splot 'sky_grid.dat' using 1:2:6 with pm3d notitle
set title '∂y/∂A'
splot 'sky_grid.dat' using 1:2:7 with pm3d notitle
set title '∂y/∂E'
splot 'sky_grid.dat' using 1:2:8 with pm3d notitle
unset multiplot
unset object 1

set terminal pngcairo size 900,600 font 'DejaVu Sans,11'
set output 'reachable_sky.png'
set cbrange [0:1]
set palette defined (0 '#d0d0d0', 1 '#2a7fff')
unset colorbox
set title "{0}: sky reachable within the strokes (blue)\nx in [{1:.1f}, {2:.1f}] in, y in [{3:.1f}, {4:.1f}] in; grey: beyond a stroke or a triangle"
splot 'sky_grid.dat' using 1:2:9 with pm3d notitle

reset
set datafile separator ','
set terminal pngcairo size 1400,600 font 'DejaVu Sans,11'
set output 'fig3_sky_angle_per_length.png'
set multiplot layout 1,2 title '{0}: sky angle per unit actuator length (memo fig. 3)'
set grid
set xlabel 'actuator length x [in]'
set logscale y
set ylabel 'dα/dx [deg/in], log scale'
set title 'lower axis'
plot 'axis_rates.csv' every ::1 using ((strcol(1) eq 'x') ? $2 : NaN):4 with lines lw 2 notitle
set xlabel 'actuator length y [in]'
set ylabel 'dβ/dy [deg/in], log scale'
set title 'upper axis'
plot 'axis_rates.csv' every ::1 using ((strcol(1) eq 'y') ? $2 : NaN):4 with lines lw 2 notitle
unset multiplot
)",
      d.name, m_to_in(d.x_stroke.lower), m_to_in(d.x_stroke.upper), m_to_in(d.y_stroke.lower),
      m_to_in(d.y_stroke.upper));
}

// ---- track
// --------------------------------------------------------------------------------------------------
struct TrackOptions {
  std::string config, site = "hcro", start, track_file, csv;
  std::optional<double> ra_deg, dec_deg, duration_s, step_s;
  double pm_ra_mas_yr = 0, pm_dec_mas_yr = 0, parallax_mas = 0, rv_km_s = 0;
  double dut1_s = 0;
  std::optional<double> pressure_hpa;
  double temperature_c = 10, humidity = 0.5, wavelength_m = 0.21;
  bool json = false;
};

void print_track(const xy::Track& t, const TrackOptions& o) {
  auto row_json = [](const xy::TrackSample& s) {
    ordered_json j;
    j["utc"] = sky::format_utc(s.utc);
    j["az_deg"] = rad_to_deg(s.azimuth);
    j["el_deg"] = rad_to_deg(s.elevation);
    const bool ok = !(s.flags & xy::kNoSolution);
    j["alpha_deg"] = ok ? ordered_json(rad_to_deg(s.alpha)) : ordered_json(nullptr);
    j["beta_deg"] = ok ? ordered_json(rad_to_deg(s.beta)) : ordered_json(nullptr);
    j["x_m"] = ok ? ordered_json(s.x) : ordered_json(nullptr);
    j["y_m"] = ok ? ordered_json(s.y) : ordered_json(nullptr);
    j["xdot_m_s"] = ok ? ordered_json(s.xdot) : ordered_json(nullptr);
    j["ydot_m_s"] = ok ? ordered_json(s.ydot) : ordered_json(nullptr);
    j["flags"] = xy::flag_names(s.flags);
    return j;
  };
  if (o.json) {
    ordered_json a = ordered_json::array();
    for (const auto& s : t.samples) a.push_back(row_json(s));
    fmt::print("{}\n", a.dump(2));
    return;
  }
  if (!o.csv.empty()) {
    std::ofstream f(o.csv);
    if (!f) throw InputError(fmt::format("{}: cannot write", o.csv));
    f << "utc,az_deg,el_deg,alpha_deg,beta_deg,x_m,y_m,xdot_m_s,ydot_m_s,flags\n";
    for (const auto& s : t.samples) {
      const bool ok = !(s.flags & xy::kNoSolution);
      f << fmt::format("{},{:.9f},{:.9f},", sky::format_utc(s.utc), rad_to_deg(s.azimuth),
                       rad_to_deg(s.elevation));
      if (ok)
        f << fmt::format("{:.9f},{:.9f},{:.9g},{:.9g},{:.6g},{:.6g},", rad_to_deg(s.alpha),
                         rad_to_deg(s.beta), s.x, s.y, s.xdot, s.ydot);
      else
        f << ",,,,,,";
      f << xy::flag_names(s.flags) << '\n';
    }
    fmt::print("{} samples written to {}; flags seen: {}\n", t.samples.size(), o.csv,
               t.flags ? xy::flag_names(t.flags) : "none");
    return;
  }
  fmt::print("{:<25} {:>10} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10}  {}\n", "utc", "az_deg", "el_deg",
             "alpha_deg", "beta_deg", "x_in", "y_in", "xdot_in_s", "ydot_in_s", "flags");
  for (const auto& s : t.samples) {
    if (s.flags & xy::kNoSolution) {
      fmt::print("{:<25} {:>10.4f} {:>9.4f} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10}  {}\n",
                 sky::format_utc(s.utc), rad_to_deg(s.azimuth), rad_to_deg(s.elevation), "-", "-", "-", "-",
                 "-", "-", xy::flag_names(s.flags));
      continue;
    }
    fmt::print("{:<25} {:>10.4f} {:>9.4f} {:>9.4f} {:>9.4f} {:>9.4f} {:>9.4f} {:>10.6f} {:>10.6f}  {}\n",
               sky::format_utc(s.utc), rad_to_deg(s.azimuth), rad_to_deg(s.elevation), rad_to_deg(s.alpha),
               rad_to_deg(s.beta), m_to_in(s.x), m_to_in(s.y), m_to_in(s.xdot), m_to_in(s.ydot),
               xy::flag_names(s.flags));
  }
  fmt::print("flags seen: {}\n", t.flags ? xy::flag_names(t.flags) : "none");
}

int run_track(const TrackOptions& o) {
  const XyMount m = load_mount(o.config);
  if (!o.track_file.empty()) {
    if (o.ra_deg || o.dec_deg || !o.start.empty())
      throw InputError(
          "--track-file takes the times and directions from the file: give no --ra-deg, --dec-deg, --start");
    const xy::Track t = xy::track_azel(m, xy::read_azel_track_file(o.track_file));
    print_track(t, o);
    return kOk;
  }
  if (!o.ra_deg || !o.dec_deg || o.start.empty() || !o.duration_s || !o.step_s)
    throw InputError(
        "track a source with --ra-deg, --dec-deg, --start, --duration-s and --step-s (or give --track-file)");
  const sky::Site site = presets::site(o.site);
  sky::Weather w;
  w.pressure = o.pressure_hpa ? units::hpa_to_pa(*o.pressure_hpa) : sky::standard_pressure(site.height);
  w.temperature = units::celsius_to_kelvin(o.temperature_c);
  w.relative_humidity = o.humidity;
  w.wavelength = o.wavelength_m;
  sky::Observer obs(site, w, sky::EarthOrientation{o.dut1_s, 0.0, 0.0});
  sky::Source s;
  s.ra = deg_to_rad(*o.ra_deg);
  s.dec = deg_to_rad(*o.dec_deg);
  s.pm_ra = units::mas_per_year_to_rad_per_s(o.pm_ra_mas_yr);
  s.pm_dec = units::mas_per_year_to_rad_per_s(o.pm_dec_mas_yr);
  s.parallax = units::mas_to_rad(o.parallax_mas);
  s.radial_velocity = o.rv_km_s * 1e3;
  const xy::Track t = xy::track_source(m, obs, s, sky::parse_utc(o.start), *o.duration_s, *o.step_s);
  if (t.dubious_year)
    fmt::print(
        stderr,
        "dishmotion: warning: ERFA reports a dubious year (the date is beyond its leap-second table)\n");
  print_track(t, o);
  return kOk;
}

}  // namespace

int xy_summary() {
  const XyMount m = presets::rpa_xy_mount();
  const XyPoint z = m.inverse(0.0, units::kPi / 2);
  fmt::print("{}: at the zenith x = {:.3f} in, y = {:.3f} in (memo: 40.181 in, 21.628 in)\n",
             m.description().name, m_to_in(z.x), m_to_in(z.y));
  const xy::SkyGrid g;
  std::array<long, 4> counts{};
  xy::for_each_direction(m, g, false, [&](double, double, PointStatus st, const XyPoint&) {
    ++counts[static_cast<std::size_t>(st)];
  });
  print_map_summary(m, g, counts);
  return kOk;
}

void add_xy_commands(CLI::App& app, Action& action) {
  CLI::App* sub = app.add_subcommand("xy", "XY mount drive equations (RPA preset by default)");
  sub->require_subcommand(1);
  {
    auto config = std::make_shared<std::string>();
    auto az = std::make_shared<double>(), el = std::make_shared<double>();
    auto json = std::make_shared<bool>(false);
    CLI::App* c = sub->add_subcommand("inverse", "Sky (az, el) → axis angles, actuator lengths and partials");
    c->add_option("--az-deg", *az, "azimuth, from North through East [deg]")->required();
    c->add_option("--el-deg", *el, "elevation [deg], 0 to 90")->required();
    c->add_flag("--json", *json, "print JSON (alpha_deg, beta_deg, x_m, y_m, x_in, y_in, partials)");
    add_mount_option(c, *config);
    c->callback([=, &action] { action = [=] { return run_inverse(*config, *az, *el, *json); }; });
  }
  {
    auto config = std::make_shared<std::string>();
    auto x_in = std::make_shared<std::optional<double>>(), y_in = std::make_shared<std::optional<double>>();
    auto x_m = std::make_shared<std::optional<double>>(), y_m = std::make_shared<std::optional<double>>();
    auto json = std::make_shared<bool>(false);
    CLI::App* c = sub->add_subcommand("forward", "Actuator lengths → sky (az, el)");
    c->add_option("--x-in", *x_in, "x actuator length [in]");
    c->add_option("--y-in", *y_in, "y actuator length [in]");
    c->add_option("--x-m", *x_m, "x actuator length [m]");
    c->add_option("--y-m", *y_m, "y actuator length [m]");
    c->add_flag("--json", *json, "print JSON (az_deg, el_deg)");
    add_mount_option(c, *config);
    c->callback(
        [=, &action] { action = [=] { return run_forward(*config, *x_in, *y_in, *x_m, *y_m, *json); }; });
  }
  {
    auto config = std::make_shared<std::string>(), csv = std::make_shared<std::string>();
    auto step = std::make_shared<double>(1.0);
    CLI::App* c =
        sub->add_subcommand("map", "Lengths and partials over the sky; encoder resolution; reachable sky");
    c->add_option("--step-deg", *step, "grid step in azimuth and elevation [deg]")->capture_default_str();
    c->add_option("--csv", *csv, "write the map to this CSV file (unit-named columns)");
    add_mount_option(c, *config);
    c->callback([=, &action] { action = [=] { return run_map(*config, *step, *csv); }; });
  }
  {
    auto config = std::make_shared<std::string>(), out = std::make_shared<std::string>();
    CLI::App* c =
        sub->add_subcommand("figures", "The memo's figures 2, 3 and 4 and the reachable sky (gnuplot)");
    c->add_option("--out", *out, "folder for the PNG figures, their CSV data and the gnuplot script")
        ->required();
    add_mount_option(c, *config);
    c->callback([=, &action] { action = [=] { return run_figures(*config, *out); }; });
  }
  {
    auto o = std::make_shared<TrackOptions>();
    CLI::App* c =
        sub->add_subcommand("track", "Track an ICRS source (ERFA) or an az/el file: lengths, speeds, flags");
    c->add_option("--ra-deg", o->ra_deg, "ICRS right ascension [deg]");
    c->add_option("--dec-deg", o->dec_deg, "ICRS declination [deg]");
    c->add_option("--pm-ra-mas-yr", o->pm_ra_mas_yr, "proper motion dRA/dt [mas/yr] (not × cos dec)");
    c->add_option("--pm-dec-mas-yr", o->pm_dec_mas_yr, "proper motion dDec/dt [mas/yr]");
    c->add_option("--parallax-mas", o->parallax_mas, "parallax [mas]");
    c->add_option("--rv-km-s", o->rv_km_s, "radial velocity [km/s]");
    c->add_option("--start", o->start, "UTC start, ISO 8601 (2026-12-13T20:00:00)");
    c->add_option("--duration-s", o->duration_s, "duration [s]");
    c->add_option("--step-s", o->step_s, "step [s]");
    c->add_option("--site", o->site, "built-in site (hcro, medicina)")->capture_default_str();
    c->add_option("--dut1-s", o->dut1_s, "UT1 − UTC [s]")->capture_default_str();
    c->add_option("--pressure-hpa", o->pressure_hpa,
                  "pressure [hPa] (default: standard at the site's height)");
    c->add_option("--temperature-c", o->temperature_c, "temperature [°C]")->capture_default_str();
    c->add_option("--humidity", o->humidity, "relative humidity, 0 to 1")->capture_default_str();
    c->add_option("--wavelength-m", o->wavelength_m, "observing wavelength [m]")->capture_default_str();
    c->add_option("--track-file", o->track_file,
                  "rows 'UTC az_deg el_deg' (satellite-pass export) instead of a source")
        ->check(CLI::ExistingFile);
    auto* csv = c->add_option("--csv", o->csv, "write the track to this CSV file");
    auto* json = c->add_flag("--json", o->json,
                             "print JSON: samples with utc, az_deg, el_deg, alpha_deg, beta_deg, "
                             "x_m, y_m, xdot_m_s, ydot_m_s, flags");
    csv->excludes(json);
    add_mount_option(c, o->config);
    c->callback([o, &action] { action = [o] { return run_track(*o); }; });
  }
}

}  // namespace dishmotion::cli
