// Compiled with -ffast-math -fopenmp-simd (src/CMakeLists.txt), which lets GCC call glibc's vector sin and
// cos
// (_ZGVbN2v_sin, and with the AVX2 clone _ZGVdN4v_sin); nothing else is in this file, so that the flags
// change nothing but these two loops. The inputs are finite (the callers check them first).

#include "vector_trig.hpp"

#include <math.h>

namespace dishmotion::detail {

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
__attribute__((target_clones("avx2", "default")))
#endif
void sin_cos_many(const double* __restrict x, double* __restrict s, double* __restrict c, std::size_t n) {
#pragma omp simd
  for (std::size_t i = 0; i < n; ++i) s[i] = sin(x[i]);
#pragma omp simd
  for (std::size_t i = 0; i < n; ++i) c[i] = cos(x[i]);
}

}  // namespace dishmotion::detail
