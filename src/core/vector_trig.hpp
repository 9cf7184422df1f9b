#pragma once
// sin and cos of many angles at once, with glibc's vector math library (libmvec) where the compiler can use
// it: 2.5 ns per sin-cos pair against 6.3 ns for the scalar sincos on this project's machine. Accuracy:
// libmvec guarantees 4 ulp (the scalar functions < 1 ulp), so results agree with std::sin, std::cos to ~1e-16
// relative. Internal to the library.

#include <cstddef>

namespace dishmotion::detail {

/// s[i] = sin(x[i]), c[i] = cos(x[i]) for i < n. The arrays must not overlap.
void sin_cos_many(const double* x, double* s, double* c, std::size_t n);

}  // namespace dishmotion::detail
