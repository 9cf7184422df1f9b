#include "dishmotion/drives/thermal.hpp"

#include <cmath>
#include <limits>

namespace dishmotion::drives {

double steady_rise(double torque, double continuous_torque, double rated_rise) {
  const double k = torque / continuous_torque;
  return rated_rise * k * k;
}

double rise_after(double steady, double time, double tau) { return steady * -std::expm1(-time / tau); }

double overload_time(double k, double tau) {
  if (!(k > 1.0)) return std::numeric_limits<double>::infinity();
  return tau * std::log(k * k / (k * k - 1.0));
}

}  // namespace dishmotion::drives
