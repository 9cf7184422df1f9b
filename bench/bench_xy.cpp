// XY mount: a full-sky map at 0.1° (3600 × 900 = 3.24 million directions, lengths and all eight partials),
// target < 0.1 s, against a straightforward loop of trigonometric calls in the same run; and tracking with
// ERFA's fast path per sample against eraAtco13 per sample (target ≥ 50×).

#include <benchmark/benchmark.h>

#include <cmath>

#include "bench_support.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/sky/observer.hpp"
#include "dishmotion/xy/sky_map.hpp"
#include "dishmotion/xy/track.hpp"

using namespace dishmotion;

namespace {

const xy::XyMount& rpa() {
  static const xy::XyMount m = presets::rpa_xy_mount();
  return m;
}

// 0.1° in azimuth (3600) and elevation 0 to 89.9° (900 rows).
xy::SkyGrid full_sky() {
  return xy::SkyGrid{units::deg_to_rad(0.1), units::deg_to_rad(0.1), 0.0, units::deg_to_rad(89.9)};
}

void BM_SkyMap_Ours(benchmark::State& state) {
  const xy::SkyGrid g = full_sky();
  long points = 0;
  for (auto _ : state) {
    double sum = 0;
    xy::for_each_direction(rpa(), g, false, [&](double, double, xy::PointStatus st, const xy::XyPoint& p) {
      if (st != xy::PointStatus::kOk) return;
      sum += p.x + p.y + p.dalpha_dA + p.dalpha_dE + p.dbeta_dA + p.dbeta_dE + p.dx_dA + p.dx_dE + p.dy_dA +
             p.dy_dE;
      ++points;
    });
    benchmark::DoNotOptimize(sum);
  }
  state.counters["directions"] = static_cast<double>(g.az_count()) * g.el_count();
  state.counters["solutions_per_map"] = static_cast<double>(points) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_SkyMap_Ours)->Unit(benchmark::kMillisecond);

void BM_SkyMap_StraightforwardTrig(benchmark::State& state) {
  // The memo's equations as written: per direction sin/cos of A and E, β = asin, α = atan, then the
  // lengths with cos(α + C) and the rates with sin(α + C), and the partials from α and β.
  const xy::SkyGrid g = full_sky();
  const auto& px = rpa().description().lower;
  const auto& py = rpa().description().upper;
  for (auto _ : state) {
    double sum = 0;
    for (int j = 0; j < g.el_count(); ++j) {
      const double E = j * g.el_step;
      for (int i = 0; i < g.az_count(); ++i) {
        const double A = i * g.az_step;
        const double beta = std::asin(std::sin(A) * std::cos(E));
        const double alpha = std::atan2(std::cos(A) * std::cos(E), std::sin(E));
        const double x =
            std::sqrt(px.a * px.a + px.b * px.b - 2 * px.a * px.b * std::cos(alpha + px.C) - px.m * px.m);
        const double y =
            std::sqrt(py.a * py.a + py.b * py.b - 2 * py.a * py.b * std::cos(beta + py.C) - py.m * py.m);
        const double dx = px.a * px.b * std::sin(alpha + px.C) / x,
                     dy = py.a * py.b * std::sin(beta + py.C) / y;
        const double cb = std::cos(beta), cb2 = cb * cb;
        const double dbeta_dA = std::cos(A) * std::cos(E) / cb, dbeta_dE = -std::sin(A) * std::sin(E) / cb;
        const double dalpha_dA = -std::sin(A) * std::cos(E) * std::sin(E) / cb2,
                     dalpha_dE = -std::cos(A) / cb2;
        sum += x + y + dalpha_dA + dalpha_dE + dbeta_dA + dbeta_dE + dx * dalpha_dA + dx * dalpha_dE +
               dy * dbeta_dA + dy * dbeta_dE;
      }
    }
    benchmark::DoNotOptimize(sum);
  }
}
BENCHMARK(BM_SkyMap_StraightforwardTrig)->Unit(benchmark::kMillisecond);

sky::Weather weather() {
  sky::Weather w;
  w.pressure = sky::standard_pressure(1043);
  w.temperature = units::celsius_to_kelvin(5);
  return w;
}
sky::Source crab() {
  sky::Source s;
  s.ra = units::deg_to_rad(83.633);
  s.dec = units::deg_to_rad(22.0145);
  return s;
}

void BM_Track_FastPath_PerSample(benchmark::State& state) {
  // One sample: Observer::observe (eraAper13 + eraAtciq + eraAtioq, eraApco13 every 60 s) and the XY mount.
  sky::Observer obs(presets::site("hcro"), weather(), sky::EarthOrientation{});
  const sky::UtcInstant t0 = sky::parse_utc("2026-12-14T05:00:00");
  long k = 0;
  for (auto _ : state) {
    const sky::Observed o =
        obs.observe(crab(), sky::add_seconds(t0, 0.1 * static_cast<double>(k++ % 100000)));
    xy::XyPoint p;
    benchmark::DoNotOptimize(rpa().evaluate(std::sin(o.azimuth), std::cos(o.azimuth), std::sin(o.elevation),
                                            std::cos(o.elevation), true, p));
    benchmark::DoNotOptimize(p);
  }
  state.counters["apco13_calls"] = obs.refreshes();
}
BENCHMARK(BM_Track_FastPath_PerSample);

void BM_Track_TrackSource_PerSample(benchmark::State& state) {
  // The library's track_source over an hour at 1 s, per sample (speeds and flags included).
  sky::Observer obs(presets::site("hcro"), weather(), sky::EarthOrientation{});
  const sky::UtcInstant t0 = sky::parse_utc("2026-12-14T05:00:00");
  for (auto _ : state) benchmark::DoNotOptimize(xy::track_source(rpa(), obs, crab(), t0, 3599.0, 1.0));
  state.SetItemsProcessed(state.iterations() * 3600);
  state.counters["ns_per_sample"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * 3600,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_Track_TrackSource_PerSample)->Unit(benchmark::kMillisecond);

void BM_Track_Atco13_PerSample(benchmark::State& state) {
  const sky::Site site = presets::site("hcro");
  const sky::Weather w = weather();
  const sky::UtcInstant t0 = sky::parse_utc("2026-12-14T05:00:00");
  long k = 0;
  for (auto _ : state) {
    const sky::Observed o = sky::observe_reference(
        crab(), site, w, {}, sky::add_seconds(t0, 0.1 * static_cast<double>(k++ % 100000)));
    xy::XyPoint p;
    benchmark::DoNotOptimize(rpa().evaluate(std::sin(o.azimuth), std::cos(o.azimuth), std::sin(o.elevation),
                                            std::cos(o.elevation), true, p));
  }
}
BENCHMARK(BM_Track_Atco13_PerSample);

[[maybe_unused]] const bool registered = [] {
  bench::compare("BM_SkyMap_Ours", "BM_SkyMap_StraightforwardTrig");
  bench::compare("BM_Track_FastPath_PerSample", "BM_Track_Atco13_PerSample");
  return true;
}();

}  // namespace
