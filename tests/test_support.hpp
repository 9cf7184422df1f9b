#pragma once
// Shared helpers of the tests: the presets as fixtures (parsed once), seeded random poses across the
// virtual-axis ranges, and an angular separation.

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <system_error>

#include "dishmotion/operations/positioner.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/sky/observer.hpp"
#include "dishmotion/subreflector/subreflector.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::test {

/// A fresh directory under the system's temporary one, removed with everything in it when it goes out of
/// scope (also when the test fails): a record's -wal and -shm files go with it.
class TempDir {
 public:
  explicit TempDir(const std::string& stem) {
    static std::atomic<int> count{0};
    path_ = std::filesystem::temp_directory_path() /
            (stem + "-" + std::to_string(::getpid()) + "-" + std::to_string(count++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  /// The path of `name` inside it.
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

/// Random cases per seeded test (DISHMOTION_RANDOM_CASES at configure time).
inline constexpr int kRandomCases = DISHMOTION_RANDOM_CASES;

/// The built-in presets, parsed once per test program.
inline const subreflector::Subreflector& medicina_subreflector() {
  static const subreflector::Subreflector s = presets::medicina_subreflector();
  return s;
}
inline const subreflector::Subreflector& hexapod() {
  static const subreflector::Subreflector s = presets::hexapod_example();
  return s;
}
inline const xy::XyMount& rpa() {
  static const xy::XyMount m = presets::rpa_xy_mount();
  return m;
}
inline const operations::Positioner& medicina_positioner() {
  static const operations::Positioner p = presets::medicina_positioner();
  return p;
}
/// The Medicina positioner's drive named `name` (Z1, X, …).
inline const drives::Actuator& medicina_drive(const std::string& name) {
  return medicina_positioner().drives().find(name).actuator;
}

/// Uniform random pose within the free virtual-axis ranges of `s` (the others zero).
inline subreflector::Pose random_pose(const subreflector::Subreflector& s, std::mt19937_64& rng) {
  subreflector::Pose p;
  for (subreflector::Dof d : s.dofs()) {
    const Range& r = s.description().pose_limits[static_cast<int>(d)];
    p[d] = std::uniform_real_distribution<double>(r.lower, r.upper)(rng);
  }
  return p;
}

/// Uniform random readings within the stroke limits of `s`.
inline subreflector::ActuatorVector random_readings(const subreflector::Subreflector& s,
                                                    std::mt19937_64& rng) {
  subreflector::ActuatorVector a(s.axis_count());
  for (int i = 0; i < a.size(); ++i) {
    const Range& r = s.description().actuators[i].stroke;
    a[i] = std::uniform_real_distribution<double>(r.lower, r.upper)(rng);
  }
  return a;
}

/// The weather of the HCRO tests (1043 m, 5 °C, 40 %, 21 cm).
inline sky::Weather hcro_weather() {
  sky::Weather w;
  w.pressure = sky::standard_pressure(1043);
  w.temperature = units::celsius_to_kelvin(5);
  w.relative_humidity = 0.4;
  w.wavelength = 0.21;
  return w;
}

/// Angle between two directions given as (azimuth, elevation) [rad], accurate at all separations.
inline double angular_separation(double a1, double e1, double a2, double e2) {
  const double x1 = std::cos(e1) * std::sin(a1), y1 = std::cos(e1) * std::cos(a1), z1 = std::sin(e1);
  const double x2 = std::cos(e2) * std::sin(a2), y2 = std::cos(e2) * std::cos(a2), z2 = std::sin(e2);
  const double cx = y1 * z2 - z1 * y2, cy = z1 * x2 - x1 * z2, cz = x1 * y2 - y1 * x2;
  return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz), x1 * x2 + y1 * y2 + z1 * z2);
}

}  // namespace dishmotion::test
