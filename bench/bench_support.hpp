#pragma once
// Shared by the benchmarks: a count of heap allocations (the global operator new is replaced in
// bench_main.cpp), and the ratios printed at the end of a run.

#include <atomic>
#include <string>

namespace dishmotion::bench {

/// Heap allocations since the program started.
long allocations();

/// Declares that benchmark `name` is compared against `baseline` (both full benchmark names); the ratio
/// baseline/name of their mean times is printed after the run.
void compare(const std::string& name, const std::string& baseline);

}  // namespace dishmotion::bench
