#include "dishmotion/sky/observer.hpp"

#include <erfa.h>
#include <fmt/format.h>

#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::sky {

// What eraApco13 computes once (the slow parts: Earth ephemeris, precession-nutation, refraction constants),
// kept so that each sample can rebuild the astrometry context with eraApco at its own Earth rotation angle.
// That keeps the diurnal aberration (the observer's velocity turning with the Earth, ~1 mas a minute) exact;
// the Earth's barycentric position and velocity are moved on under the Sun's attraction; what is held fixed
// between refreshes is precession-nutation (x, y, s) and the heliocentric position used for light deflection.
struct Observer::Context {
  eraASTROM astrom;
  double tt1, tt2, ut11, ut12;  // at the refresh epoch
  double ebpv[2][3], ehp[3];
  double x, y, s, sp, refa, refb;
};

namespace {

// ERFA's units, converted in this one place.
struct ErfaWeather {
  double phpa, tc, rh, wl_um;
};
ErfaWeather erfa_weather(const Weather& w) {
  return {units::pa_to_hpa(w.pressure), units::kelvin_to_celsius(w.temperature), w.relative_humidity,
          w.wavelength * 1e6};
}
struct ErfaSource {
  double pr, pd, px_arcsec, rv_km_s;
};
ErfaSource erfa_source(const Source& s) {
  return {s.pm_ra * units::kSecondsPerJulianYear, s.pm_dec * units::kSecondsPerJulianYear,
          s.parallax / units::kRadianPerArcsec, s.radial_velocity * 1e-3};
}

bool check_status(int status, const char* what) {
  if (status < 0) throw InputError(fmt::format("{}: ERFA refused the date (status {})", what, status));
  return status == 1;  // dubious year: a warning
}

Observed from_erfa(double aob, double zob, double hob, double dob) {
  Observed o;
  o.azimuth = aob;
  o.elevation = units::kPi / 2 - zob;
  o.hour_angle = hob;
  o.declination = dob;
  return o;
}

}  // namespace

double standard_pressure(double height) { return 101325.0 * std::exp(-height / 8150.0); }

void check_inputs(const Site& site, const Weather& w, const EarthOrientation& eo) {
  require_within("latitude", site.latitude, Range{-units::kPi / 2, units::kPi / 2}, units::Quantity::kAngle,
                 "range");
  require_finite("longitude", site.longitude);
  require_within("height", site.height, Range{-1000.0, 10000.0}, 1.0, "m", "range");
  require_within("pressure", w.pressure, Range{0.0, 2e5}, 0.01, "hPa", "range");
  require_within("temperature", w.temperature, Range{150.0, 350.0}, 1.0, "K", "range");
  require_within("relative humidity", w.relative_humidity, Range{0.0, 1.0}, 1.0, "", "range");
  require_finite("wavelength", w.wavelength);
  if (!(w.wavelength > 0)) throw InputError(fmt::format("wavelength = {} m: must be > 0", w.wavelength));
  require_within("DUT1", eo.dut1, Range{-1.0, 1.0}, 1.0, "s", "range");
  require_finite("xp", eo.xp);
  require_finite("yp", eo.yp);
}

void check_source(const Source& s) {
  require_finite("ra", s.ra);
  require_within("dec", s.dec, Range{-units::kPi / 2, units::kPi / 2}, units::Quantity::kAngle, "range");
  for (double v : {s.pm_ra, s.pm_dec, s.parallax, s.radial_velocity}) require_finite("source motion", v);
}

Observed observe_reference(const Source& source, const Site& site, const Weather& weather,
                           const EarthOrientation& eo, const UtcInstant& t) {
  const ErfaWeather w = erfa_weather(weather);
  const ErfaSource s = erfa_source(source);
  double aob, zob, hob, dob, rob, eqo;
  const int st = eraAtco13(source.ra, source.dec, s.pr, s.pd, s.px_arcsec, s.rv_km_s, t.jd1, t.jd2, eo.dut1,
                           site.longitude, site.latitude, site.height, eo.xp, eo.yp, w.phpa, w.tc, w.rh,
                           w.wl_um, &aob, &zob, &hob, &dob, &rob, &eqo);
  Observed o = from_erfa(aob, zob, hob, dob);
  o.dubious_year = check_status(st, "eraAtco13");
  return o;
}

Observer::Observer(Site site, Weather weather, EarthOrientation eo, double refresh_interval)
    : site_(std::move(site)),
      weather_(weather),
      eo_(eo),
      refresh_interval_(refresh_interval),
      ctx_(std::make_unique<Context>()) {
  check_inputs(site_, weather_, eo_);
  if (!(std::isfinite(refresh_interval) && refresh_interval > 0))
    throw InputError(fmt::format("refresh interval = {} s: must be > 0", refresh_interval));
}
Observer::~Observer() = default;
Observer::Observer(Observer&&) noexcept = default;
Observer& Observer::operator=(Observer&&) noexcept = default;

Observed Observer::observe(const Source& source, const UtcInstant& t) {
  const double age = ((t.jd1 - epoch_.jd1) + (t.jd2 - epoch_.jd2)) * units::kSecondsPerDay;
  Context& c = *ctx_;
  if (!have_context_ || std::abs(age) > refresh_interval_) {
    // The steps of eraApco13, keeping the intermediate results.
    double tai1, tai2, ehpv[2][3], r[3][3];
    dubious_ = check_status(eraUtctai(t.jd1, t.jd2, &tai1, &tai2), "eraUtctai");
    check_status(eraTaitt(tai1, tai2, &c.tt1, &c.tt2), "eraTaitt");
    dubious_ = check_status(eraUtcut1(t.jd1, t.jd2, eo_.dut1, &c.ut11, &c.ut12), "eraUtcut1") || dubious_;
    (void)eraEpv00(c.tt1, c.tt2, ehpv, c.ebpv);  // status 1: date outside 1900-2100, still usable
    for (int i = 0; i < 3; ++i) c.ehp[i] = ehpv[0][i];
    eraPnm06a(c.tt1, c.tt2, r);
    eraBpn2xy(r, &c.x, &c.y);
    c.s = eraS06(c.tt1, c.tt2, c.x, c.y);
    c.sp = eraSp00(c.tt1, c.tt2);
    const ErfaWeather w = erfa_weather(weather_);
    eraRefco(w.phpa, w.tc, w.rh, w.wl_um, &c.refa, &c.refb);
    epoch_ = t;
    have_context_ = true;
    ++refreshes_;
  }
  // The context at this instant: the Earth rotation angle from UT1 (UT1 − UTC is constant between leap
  // seconds, so UT1 moves with UTC), the barycentric position moved on with the velocity.
  const double dt_days = (t.jd1 - epoch_.jd1) + (t.jd2 - epoch_.jd2);
  // The Earth's barycentric velocity changes by the Sun's pull, a = −k²·r_h/|r_h|³ (k² = GM_sun in au³/day²).
  constexpr double kGaussK2 = 2.959122082855911e-4;
  const double rh = std::sqrt(c.ehp[0] * c.ehp[0] + c.ehp[1] * c.ehp[1] + c.ehp[2] * c.ehp[2]);
  double ebpv[2][3];
  for (int i = 0; i < 3; ++i) {
    const double a = -kGaussK2 * c.ehp[i] / (rh * rh * rh);
    ebpv[0][i] = c.ebpv[0][i] + (c.ebpv[1][i] + 0.5 * a * dt_days) * dt_days;  // au, au/day
    ebpv[1][i] = c.ebpv[1][i] + a * dt_days;
  }
  const double theta = eraEra00(c.ut11, c.ut12 + dt_days);
  eraApco(c.tt1, c.tt2 + dt_days, ebpv, c.ehp, c.x, c.y, c.s, theta, site_.longitude, site_.latitude,
          site_.height, eo_.xp, eo_.yp, c.sp, c.refa, c.refb, &c.astrom);
  const ErfaSource s = erfa_source(source);
  double ri, di, aob, zob, hob, dob, rob;
  eraAtciq(source.ra, source.dec, s.pr, s.pd, s.px_arcsec, s.rv_km_s, &ctx_->astrom, &ri, &di);
  eraAtioq(ri, di, &ctx_->astrom, &aob, &zob, &hob, &dob, &rob);
  Observed o = from_erfa(aob, zob, hob, dob);
  o.dubious_year = dubious_;
  return o;
}

}  // namespace dishmotion::sky
