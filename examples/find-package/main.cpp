// Points a vertex-room feed 4° off axis, Θ at polar angle 30°, by rotating the Medicina subreflector about
// the primary focus, and takes the readings back through the exact forward model.

#include <cmath>
#include <cstdio>
#include <dishmotion/core/units.hpp>
#include <dishmotion/presets.hpp>
#include <dishmotion/subreflector/pivot.hpp>

int main() {
  using namespace dishmotion;
  using namespace dishmotion::subreflector;
  const Subreflector s = presets::medicina_subreflector();
  const double theta = units::deg_to_rad(4.0), phi = units::deg_to_rad(30.0);
  const Pose pose = rotate_about(Pose{0, 0, 0, theta * std::cos(phi), theta * std::sin(phi), 0}, s.focus());
  const ActuatorVector a = s.inverse(pose);  // throws LimitError outside the limits
  for (int i = 0; i < a.size(); ++i)
    std::printf("%-4s %10.4f mm\n", s.actuator_names()[i].c_str(), units::m_to_mm(a[i]));
  const ForwardSolution back = s.forward(a);
  if (!back.converged) return 4;
  const double error_mm = units::m_to_mm((back.pose.position() - pose.position()).norm());
  std::printf("round trip: %d Newton steps, position error %.3g mm\n", back.iterations, error_mm);
  return error_mm < 1e-9 ? 0 : 1;
}
