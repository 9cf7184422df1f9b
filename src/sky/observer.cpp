#include "dishmotion/sky/observer.hpp"

#include <erfa.h>
#include <fmt/format.h>

#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/range.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::sky {

struct Observer::Context {
  eraASTROM astrom;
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
  require_within("latitude", site.latitude, Range{-units::kPi / 2, units::kPi / 2}, units::Quantity::kAngle, "range");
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
                           site.longitude, site.latitude, site.height, eo.xp, eo.yp, w.phpa, w.tc, w.rh, w.wl_um,
                           &aob, &zob, &hob, &dob, &rob, &eqo);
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
  if (!have_context_ || std::abs(age) > refresh_interval_) {
    const ErfaWeather w = erfa_weather(weather_);
    double eqo;
    const int st = eraApco13(t.jd1, t.jd2, eo_.dut1, site_.longitude, site_.latitude, site_.height, eo_.xp, eo_.yp,
                             w.phpa, w.tc, w.rh, w.wl_um, &ctx_->astrom, &eqo);
    dubious_ = check_status(st, "eraApco13");
    epoch_ = t;
    have_context_ = true;
    ++refreshes_;
  } else {
    double u1, u2;
    check_status(eraUtcut1(t.jd1, t.jd2, eo_.dut1, &u1, &u2), "eraUtcut1");
    eraAper13(u1, u2, &ctx_->astrom);  // the Earth rotation angle for this instant
  }
  const ErfaSource s = erfa_source(source);
  double ri, di, aob, zob, hob, dob, rob;
  eraAtciq(source.ra, source.dec, s.pr, s.pd, s.px_arcsec, s.rv_km_s, &ctx_->astrom, &ri, &di);
  eraAtioq(ri, di, &ctx_->astrom, &aob, &zob, &hob, &dob, &rob);
  Observed o = from_erfa(aob, zob, hob, dob);
  o.dubious_year = dubious_;
  return o;
}

}  // namespace dishmotion::sky
