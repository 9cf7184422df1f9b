// The service's figures (issue 10, spec service.md §8), measured on a real Service (loop thread, recorder
// thread, SQLite record) with the seven simulated Medicina axes, in real time:
//   - loop period lateness (jitter) p50/p99/max and overruns at 100 Hz and 1 kHz, and the loop's compute time
//     per period, while four stream listeners take every sample and event (as four WebSocket clients at the
//     telemetry rate would) and a command arrives every 10 ms;
//   - command accept latency through the command layer (parse, record with synchronous=FULL, check, queue);
//   - samples per second the store sustains (batched, WAL);
//   - resident memory at the start and the end of the run.
// Targets: jitter p99 ≤ 100 µs and no overrun at 100 Hz; compute p99 ≤ 20 µs; accept p99 ≤ 2 ms (over
// loopback HTTP the daemon adds its parsing and a socket round trip); store ≥ 100 000 axis samples/s.
// The baseline for the compute, in the same run: the same 100 Hz periods (and a command each) on a simulated
// clock ten times faster, periods 1 ms apart in real time, so that the loop's code and data stay in the cache
// between them: what the loop's work costs, against what a period 10 ms after the last one costs.
// Usage: dishmotion_bench_service [--seconds S] (default 20 per rate).

#include <fmt/format.h>

#include <unistd.h>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>
#include <vector>

#include "dishmotion/service/service.hpp"

using namespace dishmotion;
using namespace dishmotion::service;
using nlohmann::json;

namespace {

long rss_kib() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

double pct(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

// `scale`: the simulated clock's speed (1: real time).
void run(double rate, double seconds, const std::string& dir, double scale = 1.0) {
  std::filesystem::remove_all(dir);
  ServiceConfig c;
  c.state_dir = dir;
  c.controller.period = 1.0 / rate;
  c.time_scale = scale;
  Service s(c);
  std::atomic<long> delivered{0};
  for (int k = 0; k < 4; ++k)
    (void)s.subscribe([&](const std::string& m) { delivered += static_cast<long>(m.size() > 0); });
  const long rss0 = rss_kib();
  s.start();
  int code = 0;
  (void)s.submit({{"command", "set_elevation"}, {"args", {{"elevation_deg", 45.0}}}}, "bench", "bench", code);
  (void)s.submit({{"command", "enable"}}, "bench", "bench", code);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  (void)s.submit({{"command", "setup"}, {"args", {{"receiver", "KQW"}}}}, "bench", "bench", code);
  (void)s.submit({{"command", "elevation_tracking"}, {"args", {{"on", true}}}}, "bench", "bench", code);
  std::vector<double> accept;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  double el = 45.0;
  int k = 0;
  while (std::chrono::steady_clock::now() < end) {
    // A command every 10 ms: the elevation source, and now and then an offset (both move the axes).
    json cmd = k % 10 == 9
                   ? json{{"command", "set_offset"}, {"args", {{"kind", "user"}, {"AX_mm", 0.01 * (k % 7)}}}}
                   : json{{"command", "set_elevation"}, {"args", {{"elevation_deg", el}}}};
    el = 45.0 + 10.0 * std::sin(k * 1e-3);
    const auto t0 = std::chrono::steady_clock::now();
    (void)s.submit(cmd, "bench", "bench", code);
    accept.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    ++k;
    std::this_thread::sleep_until(t0 + std::chrono::duration<double>(0.01 / scale));
  }
  const LoopStats st = s.loop_stats();
  const long rss1 = rss_kib();
  s.stop();
  fmt::print(
      "loop {:>5.0f} Hz{}, {:.0f} s: {} periods, {} overruns ({:.3f} %); lateness p50 {:.1f} µs, p99 {:.1f} "
      "µs, max "
      "{:.1f} µs; compute p50 {:.2f} µs, p99 {:.2f} µs, max {:.1f} µs\n",
      rate, scale == 1.0 ? std::string() : fmt::format(" (clock ×{:.0f}: warm baseline)", scale), seconds,
      st.periods, st.overruns, 100.0 * static_cast<double>(st.overruns) / static_cast<double>(st.periods),
      st.late_p50 * 1e6, st.late_p99 * 1e6, st.late_max * 1e6, st.compute_p50 * 1e6, st.compute_p99 * 1e6,
      st.compute_max * 1e6);
  fmt::print(
      "  commands: {} accepted every 10 ms, accept latency p50 {:.3f} ms, p99 {:.3f} ms, max {:.3f} ms; {} "
      "stream "
      "messages to 4 listeners\n",
      accept.size(), pct(accept, 0.5) * 1e3, pct(accept, 0.99) * 1e3, pct(accept, 1.0) * 1e3,
      delivered.load());
  fmt::print("  resident memory: {} MiB at start, {} MiB at the end\n", rss0 / 1024, rss1 / 1024);
}

void store_throughput(const std::string& dir) {
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  SqliteStore store(dir + "/record.sqlite");
  std::vector<std::string> names = {"AX", "AY", "AZ1", "AZ2", "AZ3", "YP", "ZP"};
  std::vector<Sample> batch(100);  // 100 samples × 7 axes per transaction (the recorder's 100 ms at 1 kHz)
  for (std::size_t i = 0; i < batch.size(); ++i) {
    batch[i].axes = 7;
    batch[i].time = 1.8e9 + static_cast<double>(i) * 1e-3;
  }
  const int batches = 200;
  const auto t0 = std::chrono::steady_clock::now();
  for (int b = 0; b < batches; ++b) {
    for (auto& q : batch) q.time += 0.1;
    store.add_samples(batch, names);
  }
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  fmt::print("store: {:.0f} axis samples/s ({} transactions of 700 rows, WAL, synchronous=FULL)\n",
             batches * 700.0 / dt, batches);
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 20;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], "--seconds") == 0) seconds = std::atof(argv[i + 1]);
  const std::string dir =
      (std::filesystem::temp_directory_path() / fmt::format("dm-bench-{}", ::getpid())).string();
  store_throughput(dir + "-store");
  run(100, seconds, dir);
  run(1000, seconds, dir);
  run(100, seconds, dir, 10.0);
  std::filesystem::remove_all(dir);
  std::filesystem::remove_all(dir + "-store");
}
