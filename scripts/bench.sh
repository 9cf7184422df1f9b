#!/usr/bin/env bash
# Builds in Release and runs the benchmarks with repetitions; the figures in the README come from this.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release > /dev/null
cmake --build build/release -j "$(nproc)" --target dishmotion_bench _dishmotion dishmotion_bench_service dishmotiond DishmotionDS \
      $(test -f /usr/include/linuxcnc/hal.h && echo dishmotion_bench_hal)
build/release/bench/dishmotion_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true "$@"
# The Python module against a Python loop and the C++ loop (bench/bench_python.py).
PYTHONPATH=build/release/python /usr/bin/python3 bench/bench_python.py --cpp-bench build/release/bench/dishmotion_bench
# The service: in-process (loop, record, listeners) and over loopback (HTTP commands, four WebSocket clients).
build/release/bench/dishmotion_bench_service --seconds 30
/usr/bin/python3 bench/bench_api.py build/release/daemon/dishmotiond --seconds 30
/usr/bin/python3 bench/bench_api.py build/release/daemon/dishmotiond --seconds 30 --loop-rate-hz 1000
# The same, quiet and then with 200 idle connections and four full-record telemetry readers (issue 21).
/usr/bin/python3 bench/bench_api.py build/release/daemon/dishmotiond --seconds 30 --hostile
/usr/bin/python3 bench/bench_protocols.py build/release/daemon/dishmotiond --count 3000
# The operator's page in headless Chromium under the stream (bench/bench_page.py).
PYTHONPATH=build/release/python DISHMOTIOND=build/release/daemon/dishmotiond DISHMOTION_CLI=build/release/cli/dishmotion \
  /usr/bin/python3 bench/bench_page.py --seconds 30
# The Tango device server: command round trip and event latency with three devices at 10 Hz (bench/bench_tango.py).
/usr/bin/python3 bench/bench_tango.py build/release/daemon/dishmotiond build/release/daemon/DishmotionDS --count 1200 --seconds 30
# Arrays on a real Tango system (database, Starter, access control): 4, 8 and 16 antennas (bench/bench_tango_array.py).
DISHMOTION_BUILD=build/release /usr/bin/python3 bench/bench_tango_array.py --antennas 4,8,16 --rounds 40 --seconds 20
# The drives on LinuxCNC's HAL beside the simulated ones, inside a HAL session on the simulated plant (stopped by
# its pid); skipped without HAL.
if [ -x build/release/bench/dishmotion_bench_hal ]; then
  fifo=$(mktemp -u)
  mkfifo "$fifo"
  scripts/hal-sim.sh packaging/hal/sim-medicina.hal > "$fifo" 2>&1 &
  hal_pid=$!
  trap 'kill "$hal_pid" 2>/dev/null; rm -f "$fifo"' EXIT
  timeout 60 grep -q -m1 "HAL ready" "$fifo"
  cat "$fifo" > /dev/null &
  build/release/bench/dishmotion_bench_hal --periods 20000
  kill "$hal_pid"
  wait "$hal_pid" || true
fi
