#pragma once
/// @file
/// Tracking with an XY mount (spec xy-mount.md §4): a time series of az/el commands, from an ICRS source
/// (through ERFA, sky/observer.hpp) or from a file of (time, az, el) rows as satellite-pass software exports
/// them, to axis angles, actuator lengths and actuator speeds, each sample flagged where a limit is exceeded
/// or a keyhole is near.

#include <string>
#include <string_view>
#include <vector>

#include "dishmotion/sky/observer.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::xy {

/// Flags of a track sample (a bit set).
enum TrackFlag : unsigned {
  kBelowElevationLimit = 1u << 0,  ///< elevation below the mount's elevation limit (or the horizon)
  kStrokeExceeded = 1u << 1,       ///< x or y outside its stroke
  kSpeedExceeded = 1u << 2,        ///< |ẋ| or |ẏ| above its maximum
  kNearKeyhole = 1u << 3,          ///< closer to a keyhole than the mount's keyhole_warning
  kNoSolution = 1u << 4,           ///< at a keyhole or outside the triangles: no α, β, x, y
};
/// "below_elevation_limit|speed_exceeded", or "" for none.
std::string flag_names(unsigned flags);

struct TrackSample {
  sky::UtcInstant utc;
  double azimuth = 0.0, elevation = 0.0;  ///< observed [rad]
  double alpha = 0.0, beta = 0.0;         ///< [rad]
  double x = 0.0, y = 0.0;                ///< actuator lengths [m]
  double xdot = 0.0, ydot = 0.0;          ///< actuator speeds [m/s]
  double keyhole_distance = 0.0;          ///< [rad]
  unsigned flags = 0;
};

struct Track {
  std::vector<TrackSample> samples;
  bool dubious_year = false;  ///< ERFA warned that the date is beyond its leap-second table
  unsigned flags = 0;         ///< union of the samples' flags
};

/// [rad/s]: the rate of the Earth rotation angle, with which a sidereal source turns about the pole.
inline constexpr double kEarthRotationRate = 7.292115855306589e-5;

/// Tracks an ICRS source from `start` for `duration` [s] every `step` [s] (the end included when it falls on
/// a step). Speeds are geometric: the pointing turns about the Earth's axis at kEarthRotationRate
/// (refraction's change of rate is neglected), so they are exact at the zenith too. Throws InputError for a
/// bad span.
Track track_source(const XyMount& mount, sky::Observer& observer, const sky::Source& source,
                   const sky::UtcInstant& start, double duration, double step);

/// One row of an az/el track file.
struct AzElRow {
  sky::UtcInstant utc;
  double azimuth = 0.0, elevation = 0.0;  ///< [rad]
  int line = 0;
};

/// Reads rows "TIME AZ_DEG EL_DEG" (ISO 8601 UTC; separated by spaces, tabs or commas); '#' starts a comment;
/// a first line naming the columns (containing "az") is skipped. Times must increase. Each bad row is a
/// ConfigError "<source>:<line>: …".
std::vector<AzElRow> parse_azel_track(std::string_view text, std::string_view source);
std::vector<AzElRow> read_azel_track_file(const std::string& path);

/// Tracks the rows; speeds by central differences of the lengths (one-sided at the ends).
Track track_azel(const XyMount& mount, const std::vector<AzElRow>& rows);

}  // namespace dishmotion::xy
