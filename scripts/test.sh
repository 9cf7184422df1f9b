#!/usr/bin/env bash
# Builds and runs every test of dishmotion, as CI does:
#   1. a Release build with warnings as errors, its unit tests (ctest) and a short benchmark smoke run;
#   2. the tests again, built by clang, under AddressSanitizer and UndefinedBehaviorSanitizer (the service's loop, commands and
#      record included; the daemon's HTTP front and the command-line tool are left out, to keep CI within its time);
#   3. an install, a small program built against the installed package with find_package(dishmotion), and the
#      installed Python module imported from the install prefix;
#   4. every parser and every service input (command bodies, the API router, the MSCU, rotctld) under
#      libFuzzer with ASan and UBSan, a short bounded run each (scripts/fuzz.sh), from the
#      build of step 2.
# The layer order of the includes is checked by ctest (test `layers`, scripts/check_layers.py).
# The Python tests (pytest) run in step 1 as the ctest test python_tests.
# Run scripts/setup.sh first on a fresh machine (the README's command does). Build folders: build/ci-*.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)
gen=()
command -v ninja >/dev/null && gen=(-G Ninja)

echo "== 1/4 Release build, -Werror, tests [$(date -u +%H:%M:%S)]"
# The tests and benchmarks at -O1 (DISHMOTION_QUICK_TEST_BUILD): half their compile time on this 2-core machine;
# the library, the tools and the Python module are Release as installed.
cmake -S . -B build/ci-release "${gen[@]}" -DCMAKE_BUILD_TYPE=Release -DDISHMOTION_WERROR=ON \
      -DDISHMOTION_QUICK_TEST_BUILD=ON
cmake --build build/ci-release -j "$jobs"
ctest --test-dir build/ci-release --output-on-failure -j "$jobs"
# The benchmarks must run (their figures are measured by hand: scripts/bench.sh).
build/ci-release/bench/dishmotion_bench --benchmark_min_time=0.01 > build/ci-release/bench-smoke.txt
echo "benchmark smoke run: ok"

echo "== 2/4 AddressSanitizer + UndefinedBehaviorSanitizer (clang, with the fuzz targets of step 4) [$(date -u +%H:%M:%S)]"
# -O1 -g1 (line tables for the reports): half the compile time of -O2 -g on this 2-core machine. clang, and
# the libFuzzer instrumentation, so that one build serves the tests here and the fuzzing of step 4 (the
# library is compiled once for both); a second compiler's warnings, as errors, come with it.
# The command-line tool is left out here (a fifth of this build's compile time; its flags and outputs are
# tested in step 1, the library parsers it calls here and by the fuzzers), and the seeded random tests run a
# quarter of their cases (DISHMOTION_RANDOM_CASES: the same code paths, several times slower under ASan).
cmake -S . -B build/ci-sanitize "${gen[@]}" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DDISHMOTION_WERROR=ON -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
      -DDISHMOTION_SANITIZE=ON -DDISHMOTION_FUZZ=ON -DDISHMOTION_BUILD_BENCHMARKS=OFF -DDISHMOTION_BUILD_DAEMON=OFF \
      -DDISHMOTION_BUILD_CLI=OFF -DDISHMOTION_RANDOM_CASES=25000
cmake --build build/ci-sanitize -j "$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build/ci-sanitize --output-on-failure -j "$jobs"

echo "== 3/4 install, and find_package(dishmotion) from a separate project [$(date -u +%H:%M:%S)]"
prefix="$PWD/build/ci-install"
rm -rf "$prefix" build/ci-consumer
cmake --install build/ci-release --prefix "$prefix"
cmake -S examples/find-package -B build/ci-consumer "${gen[@]}" -DCMAKE_PREFIX_PATH="$prefix"
cmake --build build/ci-consumer -j "$jobs"
build/ci-consumer/point_feed
"$prefix/bin/dishmotion" --version
PYTHONPATH="$prefix/lib/python3/dist-packages" /usr/bin/python3 -c \
  'import dishmotion as dm; print("python module", dm.__version__, "from", dm.__file__); dm.medicina_subreflector()'

echo "== 4/4 fuzzing: each of the 15 targets for 2 s (the long runs: scripts/fuzz.sh --runs 10000000) [$(date -u +%H:%M:%S)]"
FUZZ_BUILD_DIR=build/ci-sanitize scripts/fuzz.sh --seconds 2
echo "all tests passed"
