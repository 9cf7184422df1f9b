#pragma once
/// @file
/// ICRS catalogue positions to observed azimuth and elevation for a site, time and weather, with the IAU SOFA
/// algorithms as provided by ERFA (spec xy-mount.md §4).
///
/// Two ways: `observe_reference` calls eraAtco13 for each instant (about 50 µs: it recomputes the whole
/// astrometry context); `Observer` is the fast path that eraAtco13 is built from. Once per refresh interval
/// it does the slow steps of eraApco13 (Earth ephemeris eraEpv00, precession-nutation eraPnm06a, eraS06,
/// refraction constants); for each instant it rebuilds the context with eraApco at that instant's Earth
/// rotation angle, with the Earth's barycentric position and velocity moved on under the Sun's attraction,
/// then eraAtciq (ICRS → CIRS) and eraAtioq (CIRS → observed). The per-instant eraApco keeps the diurnal
/// aberration exact (it turns by ~1 mas a minute; eraAper13 alone would freeze it). With the default 300 s
/// refresh it agrees with eraAtco13 to 0.3 mas (tested to better than 1 mas; 0.05 mas at 60 s).
///
/// Units are SI: angles [rad], pressure [Pa], temperature [K], wavelength [m], proper motion [rad/s],
/// radial velocity [m/s]; converted to ERFA's units (hPa, °C, µm, rad/yr, km/s) here only. Polar motion is
/// taken as zero unless given. ERFA's status +1 ("dubious year": a date after its leap-second table) is a
/// warning, reported in `dubious_year`; −1 (unacceptable date) is an InputError.

#include <memory>
#include <string>

#include "dishmotion/sky/time.hpp"

namespace dishmotion::sky {

struct Site {
  std::string name;
  double latitude = 0.0;   ///< geodetic, North positive [rad]
  double longitude = 0.0;  ///< East positive [rad]
  double height = 0.0;     ///< above the WGS84 ellipsoid [m]
};

struct Weather {
  double pressure = 0.0;           ///< [Pa]; 0 turns refraction off
  double temperature = 283.15;     ///< [K]
  double relative_humidity = 0.5;  ///< 0 to 1
  double wavelength = 0.21;        ///< [m]; above 100 µm ERFA uses its radio refraction model
};

/// Standard pressure at a height [m], from the barometric formula with an 8.15 km scale height [Pa].
double standard_pressure(double height);

struct Source {
  double ra = 0.0;               ///< ICRS right ascension [rad]
  double dec = 0.0;              ///< ICRS declination [rad]
  double pm_ra = 0.0;            ///< dRA/dt [rad/s] (not multiplied by cos dec, as ERFA's pr)
  double pm_dec = 0.0;           ///< dDec/dt [rad/s]
  double parallax = 0.0;         ///< [rad]
  double radial_velocity = 0.0;  ///< [m/s], positive receding
};

struct EarthOrientation {
  double dut1 = 0.0;  ///< UT1 − UTC [s]
  double xp = 0.0;    ///< polar motion [rad]
  double yp = 0.0;    ///< [rad]
};

/// Observed position.
struct Observed {
  double azimuth = 0.0;      ///< from North through East [rad]
  double elevation = 0.0;    ///< including refraction [rad]
  double hour_angle = 0.0;   ///< observed, West positive [rad]
  double declination = 0.0;  ///< observed [rad]
  bool dubious_year = false;
};

/// Validates the inputs (finite; latitude in ±90°; humidity in [0, 1]; pressure, temperature, wavelength
/// non-negative or positive): throws InputError naming the value.
void check_inputs(const Site& site, const Weather& weather, const EarthOrientation& eo);
void check_source(const Source& source);

/// eraAtco13 at one instant.
Observed observe_reference(const Source& source, const Site& site, const Weather& weather,
                           const EarthOrientation& eo, const UtcInstant& t);

/// The fast path. Not thread-safe (it caches the astrometry context); one per thread.
class Observer {
 public:
  /// refresh_interval [s]: how old the astrometry context may grow before eraApco13 is called again.
  Observer(Site site, Weather weather, EarthOrientation eo, double refresh_interval = 300.0);
  ~Observer();
  Observer(Observer&&) noexcept;
  Observer& operator=(Observer&&) noexcept;

  Observed observe(const Source& source, const UtcInstant& t);
  const Site& site() const { return site_; }
  int refreshes() const { return refreshes_; }  ///< eraApco13 calls so far

 private:
  Site site_;
  Weather weather_;
  EarthOrientation eo_;
  double refresh_interval_;
  struct Context;  // ERFA's eraASTROM, kept out of this header; allocated once
  std::unique_ptr<Context> ctx_;
  bool have_context_ = false;
  bool dubious_ = false;
  UtcInstant epoch_{};
  int refreshes_ = 0;
};

}  // namespace dishmotion::sky
