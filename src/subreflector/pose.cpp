#include "dishmotion/subreflector/pose.hpp"

namespace dishmotion::subreflector {

std::string_view dof_name(Dof d) {
  switch (d) {
    case Dof::kX:
      return "x";
    case Dof::kY:
      return "y";
    case Dof::kZ:
      return "z";
    case Dof::kThetaX:
      return "theta_x";
    case Dof::kThetaY:
      return "theta_y";
    case Dof::kThetaZ:
      return "theta_z";
  }
  return "?";
}

double& Pose::operator[](Dof d) {
  switch (d) {
    case Dof::kX:
      return x;
    case Dof::kY:
      return y;
    case Dof::kZ:
      return z;
    case Dof::kThetaX:
      return theta_x;
    case Dof::kThetaY:
      return theta_y;
    case Dof::kThetaZ:
      break;
  }
  return theta_z;
}

double Pose::operator[](Dof d) const { return const_cast<Pose&>(*this)[d]; }

}  // namespace dishmotion::subreflector
