// Subreflector kinematics: exact inverse (target ≤ 100 ns), exact forward solve to 1e-9 mm (target ≤ 1 µs),
// no heap allocation per call; the forward solve against GSL's gsl_multiroot hybrid solvers on the same
// equations and tolerance, both from the alignment position (target ratio ≥ 5), and warm-started from the
// previous answer as in a control loop.

#include <benchmark/benchmark.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_multiroots.h>

#include <map>
#include <random>
#include <vector>

#include "bench_support.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/subreflector.hpp"

using namespace dishmotion;
using namespace dishmotion::subreflector;

namespace {

constexpr int kPoses = 1024;  // cycled through, so that no call sees the same input twice in a row

const Subreflector& medicina() {
  static const Subreflector s = presets::medicina_subreflector();
  return s;
}
const Subreflector& hexapod() {
  static const Subreflector s = presets::hexapod_example();
  return s;
}

// Random poses over the virtual-axis ranges (seeded), and their exact strokes.
struct Inputs {
  std::vector<Pose> poses;
  std::vector<ActuatorVector> strokes;
};
const Inputs& inputs(const Subreflector& s) {
  static std::map<const Subreflector*, Inputs> cache;
  auto [it, fresh] = cache.try_emplace(&s);
  if (fresh) {
    std::mt19937_64 rng(2026);
    for (int k = 0; k < kPoses; ++k) {
      Pose p;
      for (Dof d : s.dofs()) {
        const Range& r = s.description().pose_limits[static_cast<int>(d)];
        p[d] = std::uniform_real_distribution<double>(r.lower, r.upper)(rng);
      }
      it->second.poses.push_back(p);
      it->second.strokes.push_back(s.exact().strokes(p));
    }
  }
  return it->second;
}

void allocation_counter(benchmark::State& state, long before) {
  state.counters["allocs_per_call"] = benchmark::Counter(static_cast<double>(bench::allocations() - before) /
                                                         static_cast<double>(state.iterations()));
}

void BM_LinearInverse(benchmark::State& state) {
  const auto& in = inputs(medicina());
  const LinearModel& m = medicina().linear();
  std::size_t k = 0;
  const long before = bench::allocations();
  for (auto _ : state) benchmark::DoNotOptimize(m.strokes(in.poses[k++ & (kPoses - 1)]));
  allocation_counter(state, before);
}
BENCHMARK(BM_LinearInverse);

void exact_inverse(benchmark::State& state, const Subreflector& s) {
  const auto& in = inputs(s);
  const ExactModel& m = s.exact();
  std::size_t k = 0;
  const long before = bench::allocations();
  for (auto _ : state) benchmark::DoNotOptimize(m.strokes(in.poses[k++ & (kPoses - 1)]));
  allocation_counter(state, before);
}
void BM_ExactInverse_Medicina(benchmark::State& state) { exact_inverse(state, medicina()); }
void BM_ExactInverse_Hexapod(benchmark::State& state) { exact_inverse(state, hexapod()); }
BENCHMARK(BM_ExactInverse_Medicina);
BENCHMARK(BM_ExactInverse_Hexapod);

void BM_CheckedInverse_Medicina(benchmark::State& state) {
  // The checked interface (limits on pose and readings), on poses within the limits.
  std::vector<Pose> ok;
  for (const Pose& p : inputs(medicina()).poses) {
    try {
      (void)medicina().inverse(p);
      ok.push_back(p);
    } catch (const LimitError&) {
    }
  }
  std::size_t k = 0;
  const long before = bench::allocations();
  for (auto _ : state) benchmark::DoNotOptimize(medicina().inverse(ok[k++ % ok.size()]));
  allocation_counter(state, before);
}
BENCHMARK(BM_CheckedInverse_Medicina);

void exact_forward(benchmark::State& state, const Subreflector& s) {
  const auto& in = inputs(s);
  const ExactModel& m = s.exact();
  std::size_t k = 0;
  long steps = 0, failures = 0;
  const long before = bench::allocations();
  for (auto _ : state) {
    const ForwardSolution sol = m.solve(in.strokes[k++ & (kPoses - 1)]);
    steps += sol.iterations;
    failures += !sol.converged;
    benchmark::DoNotOptimize(sol);
  }
  allocation_counter(state, before);
  state.counters["newton_steps"] =
      benchmark::Counter(static_cast<double>(steps) / static_cast<double>(state.iterations()));
  state.counters["failures"] = static_cast<double>(failures);
}
void BM_ExactForward_Medicina_FromAlignment(benchmark::State& state) { exact_forward(state, medicina()); }
void BM_ExactForward_Hexapod_FromAlignment(benchmark::State& state) { exact_forward(state, hexapod()); }
BENCHMARK(BM_ExactForward_Medicina_FromAlignment);
BENCHMARK(BM_ExactForward_Hexapod_FromAlignment);

void BM_ExactForward_Medicina_WarmStart(benchmark::State& state) {
  // A control loop: 10 Hz samples of a slow track (θ changing by 0.001°/sample, z by 1 µm), each solve
  // starting from the previous answer.
  const ExactModel& m = medicina().exact();
  std::vector<ActuatorVector> track;
  for (int k = 0; k < kPoses; ++k) {
    const double t = 0.1 * k;
    track.push_back(m.strokes(Pose{0.01, -0.02, 0.01 + 1e-5 * t, 0.02 + 1.7e-6 * t, -0.01 + 1e-6 * t, 0}));
  }
  Pose previous = m.solve(track[0]).pose;
  std::size_t k = 0;
  long steps = 0;
  const long before = bench::allocations();
  for (auto _ : state) {
    const std::size_t i = k++ & (kPoses - 1);
    if (i == 0) previous = m.solve(track[0]).pose;
    const ForwardSolution sol = m.solve(track[i], previous);
    previous = sol.pose;
    steps += sol.iterations;
    benchmark::DoNotOptimize(sol);
  }
  allocation_counter(state, before);
  state.counters["newton_steps"] =
      benchmark::Counter(static_cast<double>(steps) / static_cast<double>(state.iterations()));
}
BENCHMARK(BM_ExactForward_Medicina_WarmStart);

// ---- GSL: the same equations (strokes(pose) − target = 0), the same tolerance, from the alignment position.
struct GslProblem {
  const ExactModel* model;
  const ActuatorVector* target;
};

int gsl_f(const gsl_vector* x, void* params, gsl_vector* f) {
  const auto* p = static_cast<const GslProblem*>(params);
  PoseVector v(p->model->axis_count());
  for (int i = 0; i < v.size(); ++i) v[i] = gsl_vector_get(x, static_cast<std::size_t>(i));
  const ActuatorVector s = p->model->strokes(p->model->from_vector(v));
  for (int i = 0; i < v.size(); ++i) gsl_vector_set(f, static_cast<std::size_t>(i), s[i] - (*p->target)[i]);
  return GSL_SUCCESS;
}
int gsl_df(const gsl_vector* x, void* params, gsl_matrix* J) {
  const auto* p = static_cast<const GslProblem*>(params);
  PoseVector v(p->model->axis_count());
  for (int i = 0; i < v.size(); ++i) v[i] = gsl_vector_get(x, static_cast<std::size_t>(i));
  const Jacobian Jm = p->model->jacobian(p->model->from_vector(v));
  for (int i = 0; i < v.size(); ++i)
    for (int j = 0; j < v.size(); ++j)
      gsl_matrix_set(J, static_cast<std::size_t>(i), static_cast<std::size_t>(j), Jm(i, j));
  return GSL_SUCCESS;
}
int gsl_fdf(const gsl_vector* x, void* params, gsl_vector* f, gsl_matrix* J) {
  gsl_f(x, params, f);
  return gsl_df(x, params, J);
}

// GSL's residual test is on Σ|fᵢ|; ours on max |fᵢ|: with the same 1e-13 m, GSL's is the stricter by at most
// a factor of n. Both are far below 1e-9 mm in the pose.
constexpr double kTolerance = 1e-13;

// One GSL solve per iteration, from the alignment position, on cycling targets; counts steps and failures.
template <class Solver, class Function>
void gsl_solves(benchmark::State& state, Solver* solver, Function* fn, GslProblem& prob,
                int (*set)(Solver*, Function*, const gsl_vector*), int (*iterate)(Solver*)) {
  const auto& in = inputs(medicina());
  gsl_vector* x0 = gsl_vector_calloc(static_cast<std::size_t>(prob.model->axis_count()));
  std::size_t k = 0;
  long steps = 0, failures = 0;
  for (auto _ : state) {
    prob.target = &in.strokes[k++ & (kPoses - 1)];
    gsl_vector_set_zero(x0);
    set(solver, fn, x0);
    int status = GSL_CONTINUE, iter = 0;
    while (status == GSL_CONTINUE && iter < 100) {
      ++iter;
      if (iterate(solver)) break;
      status = gsl_multiroot_test_residual(solver->f, kTolerance);
    }
    steps += iter;
    failures += status != GSL_SUCCESS;
    benchmark::DoNotOptimize(solver->x);
  }
  state.counters["steps"] =
      benchmark::Counter(static_cast<double>(steps) / static_cast<double>(state.iterations()));
  state.counters["failures"] = static_cast<double>(failures);
  gsl_vector_free(x0);
}

void BM_GslHybrids_Medicina_FromAlignment(benchmark::State& state) {
  // The derivative-free hybrid solver (finite-difference Jacobian), the approach of the older controller.
  gsl_set_error_handler_off();  // failures are counted, not aborted on
  const ExactModel& m = medicina().exact();
  const std::size_t n = static_cast<std::size_t>(m.axis_count());
  GslProblem prob{&m, nullptr};
  gsl_multiroot_function fn{&gsl_f, n, &prob};
  gsl_multiroot_fsolver* solver = gsl_multiroot_fsolver_alloc(gsl_multiroot_fsolver_hybrids, n);
  gsl_solves(state, solver, &fn, prob, &gsl_multiroot_fsolver_set, &gsl_multiroot_fsolver_iterate);
  gsl_multiroot_fsolver_free(solver);
}
BENCHMARK(BM_GslHybrids_Medicina_FromAlignment);

void BM_GslHybridsj_Medicina_FromAlignment(benchmark::State& state) {
  // The hybrid solver given our analytic Jacobian.
  gsl_set_error_handler_off();
  const ExactModel& m = medicina().exact();
  const std::size_t n = static_cast<std::size_t>(m.axis_count());
  GslProblem prob{&m, nullptr};
  gsl_multiroot_function_fdf fn{&gsl_f, &gsl_df, &gsl_fdf, n, &prob};
  gsl_multiroot_fdfsolver* solver = gsl_multiroot_fdfsolver_alloc(gsl_multiroot_fdfsolver_hybridsj, n);
  gsl_solves(state, solver, &fn, prob, &gsl_multiroot_fdfsolver_set, &gsl_multiroot_fdfsolver_iterate);
  gsl_multiroot_fdfsolver_free(solver);
}
BENCHMARK(BM_GslHybridsj_Medicina_FromAlignment);

[[maybe_unused]] const bool registered = [] {
  bench::compare("BM_ExactInverse_Medicina", "BM_LinearInverse");
  bench::compare("BM_ExactForward_Medicina_FromAlignment", "BM_GslHybrids_Medicina_FromAlignment");
  bench::compare("BM_ExactForward_Medicina_FromAlignment", "BM_GslHybridsj_Medicina_FromAlignment");
  bench::compare("BM_ExactForward_Medicina_WarmStart", "BM_ExactForward_Medicina_FromAlignment");
  return true;
}();

}  // namespace
