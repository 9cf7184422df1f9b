#!/usr/bin/env bash
# Builds the libFuzzer targets of the parsers (clang, ASan + UBSan; fuzz/CMakeLists.txt) and runs each on its
# seed corpus (fuzz/corpus/<name>, copied to build/fuzz/work so that the repository's corpus stays as it is).
#   scripts/fuzz.sh --seconds S [NAME...]   each target for S seconds (the test command: a short bounded run)
#   scripts/fuzz.sh --runs N [NAME...]      each target for N executions (the long run: 10000000)
# FUZZ_MAX_LEN (bytes, default 16384) bounds the inputs; the long run used 4096 (the presets are seeds either way).
# Prints one line per target: executions, time, and the corpus size; exits non-zero on the first finding
# (libFuzzer leaves the crashing input in build/fuzz/findings/<name>/).
set -euo pipefail
cd "$(dirname "$0")/.."
limit=(-max_total_time=10)
if [ "${1:-}" = "--seconds" ]; then limit=(-max_total_time="$2"); shift 2;
elif [ "${1:-}" = "--runs" ]; then limit=(-runs="$2"); shift 2; fi
gen=()
command -v ninja >/dev/null && gen=(-G Ninja)
# FUZZ_BUILD_DIR: a build with DISHMOTION_FUZZ=ON already made (CI's sanitizer build); else build/fuzz, the
# library and the fuzz targets only.
build=${FUZZ_BUILD_DIR:-}
if [ -z "$build" ]; then
  build=build/fuzz
  cmake -S . -B "$build" "${gen[@]}" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
        -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DDISHMOTION_FUZZ=ON -DDISHMOTION_BUILD_CLI=OFF \
        -DDISHMOTION_BUILD_TESTS=OFF -DDISHMOTION_BUILD_BENCHMARKS=OFF > /dev/null
  cmake --build "$build" -j "$(nproc)" > /dev/null
fi
names=("$@")
if ((${#names[@]} == 0)); then
  names=(); for d in fuzz/corpus/*/; do names+=("$(basename "$d")"); done
fi
for name in "${names[@]}"; do
  work=$build/work/$name findings=$build/findings/$name
  mkdir -p "$work" "$findings"
  cp -n fuzz/corpus/"$name"/* "$work"/ 2>/dev/null || true
  log=$build/$name.log
  # The targets with a running service (api, mscu, rotctld): its threads allocate across inputs, so that
  # libFuzzer's per-input leak check would scan the whole heap after nearly every input (60 inputs/s instead
  # of thousands); leaks are still checked once, at exit (ASAN_OPTIONS detect_leaks=1).
  per_input=(); case $name in api|mscu|rotctld) per_input=(-detect_leaks=0) ;; esac
  # -timeout: an input that takes 20 s is a hang (wall clock: generous, so that a loaded machine gives no false
  # finding; an input takes milliseconds); -rss_limit_mb: one that takes 2 GB is a finding too.
  if ! ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
       "$build"/fuzz/fuzz_"$name" "${limit[@]}" "${per_input[@]}" -timeout=20 -rss_limit_mb=2048 -max_len="${FUZZ_MAX_LEN:-16384}" \
       -artifact_prefix="$findings/" -print_final_stats=1 "$work" > "$log" 2>&1; then
    echo "fuzz $name: FINDING (see $log and $findings/)"; tail -30 "$log"; exit 1
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  secs=$(grep -o 'Done [0-9]* runs in [0-9]* second' "$log" | grep -o 'in [0-9]*' | grep -o '[0-9]*' || echo "?")
  echo "fuzz $name: $runs executions in ${secs} s, no finding; corpus $(ls "$work" | wc -l) inputs"
done
