#include "dishmotion/subreflector/mechanism.hpp"

#include <fmt/format.h>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/rotation.hpp"

namespace dishmotion::subreflector {
namespace {

constexpr Dof kRotationDofs[3] = {Dof::kThetaX, Dof::kThetaY, Dof::kThetaZ};

[[noreturn]] void invalid(const std::string& mechanism, const std::string& what) {
  throw Error(ErrorKind::kConfig, fmt::format("mechanism '{}': {}", mechanism, what));
}

double max_abs(const ActuatorVector& v) { return v.size() == 0 ? 0.0 : v.cwiseAbs().maxCoeff(); }

}  // namespace

ExactModel::ExactModel(MechanismDescription description) : d_(std::move(description)) {
  const int n_rot = static_cast<int>(d_.free_rotations[0]) + d_.free_rotations[1] + d_.free_rotations[2];
  const int n_stages = static_cast<int>(d_.stages.size());
  const int n_guides = static_cast<int>(d_.guides.size());
  const int n_legs = static_cast<int>(d_.legs.size());
  n_ = 3 + n_rot;
  if (n_stages != n_guides)
    invalid(d_.name, fmt::format("{} prismatic stages but {} guides: each stage must be matched by a guide that "
                                 "holds one coordinate of the mirror relative to the carriage",
                                 n_stages, n_guides));
  if (n_guides > 3) invalid(d_.name, fmt::format("{} guides: at most 3 (x, y, z)", n_guides));
  if (n_legs != 3 - n_guides + n_rot)
    invalid(d_.name, fmt::format("{} legs, but {} free pose coordinates (3 positions + {} rotations) less {} "
                                 "guided ones need {} legs",
                                 n_legs, n_, n_rot, n_guides, 3 - n_guides + n_rot));

  for (const auto& s : d_.stages) {
    if (!s.direction.allFinite() || std::abs(s.direction.norm() - 1.0) > 1e-9)
      invalid(d_.name, fmt::format("stage '{}': direction must be a unit vector (norm {})", s.name, s.direction.norm()));
    names_.push_back(s.name);
  }
  for (const auto& l : d_.legs) names_.push_back(l.name);
  for (int i = 0; i < 3; ++i) dofs_.push_back(static_cast<Dof>(i));
  for (int i = 0; i < 3; ++i)
    if (d_.free_rotations[i]) dofs_.push_back(kRotationDofs[i]);

  stage_dirs_.resize(3, n_stages);
  for (int k = 0; k < n_stages; ++k) stage_dirs_.col(k) = d_.stages[k].direction;
  if (n_guides > 0) {
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 3, 3> gu(n_guides, n_stages);
    for (int g = 0; g < n_guides; ++g) {
      const int axis = d_.guides[g].axis;
      if (axis < 0 || axis > 2) invalid(d_.name, fmt::format("guide {}: axis {} is not x, y or z", g + 1, axis));
      gu.row(g) = stage_dirs_.row(axis);
      guide_home_.push_back(d_.guides[g].point[axis]);
    }
    const Eigen::FullPivLU<decltype(gu)> lu(gu);
    if (!lu.isInvertible() || std::abs(gu.determinant()) < 1e-9)
      invalid(d_.name, "the stages cannot move the carriage along the guided coordinates (stage directions "
                       "projected on the guided axes are singular)");
    guide_solve_ = lu.inverse();
  }
  for (const auto& l : d_.legs) {
    const double len = (l.joint - l.pivot).norm();
    if (!(len > 1e-6)) invalid(d_.name, fmt::format("leg '{}': pivot and joint coincide", l.name));
    home_length_.push_back(len);
  }
  if (n_ > kMaxAxes) invalid(d_.name, fmt::format("{} axes: at most {}", n_, kMaxAxes));
  const Jacobian j0 = jacobian(Pose{});
  const Eigen::MatrixXd j0d = j0;
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(j0d);
  const auto& sv = svd.singularValues();
  if (!(sv[sv.size() - 1] > 1e-9 * sv[0]))
    invalid(d_.name, "singular in the alignment position: the legs and guides do not fix every free coordinate");
}

PoseVector ExactModel::to_vector(const Pose& pose) const {
  PoseVector v(n_);
  for (int i = 0; i < n_; ++i) v[i] = pose[dofs_[i]];
  return v;
}

Pose ExactModel::from_vector(const PoseVector& v) const {
  Pose p;
  for (int i = 0; i < n_; ++i) p[dofs_[i]] = v[i];
  return p;
}

ActuatorVector ExactModel::strokes(const Pose& pose) const {
  const double tz = d_.free_rotations[2] ? pose.theta_z : 0.0;
  const double tx = d_.free_rotations[0] ? pose.theta_x : 0.0;
  const double ty = d_.free_rotations[1] ? pose.theta_y : 0.0;
  const Eigen::Matrix3d R = rotation_xyz(tx, ty, tz);
  const Eigen::Vector3d t = pose.position();
  const int ns = static_cast<int>(d_.stages.size());
  ActuatorVector out(n_);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  if (ns > 0) {
    Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, 3, 1> w(ns);
    for (int g = 0; g < ns; ++g) {
      const Guide& gd = d_.guides[g];
      w[g] = t[gd.axis] + R.row(gd.axis).dot(gd.point) - guide_home_[g];
    }
    const auto q = (guide_solve_ * w).eval();
    out.head(ns) = q;
    c = stage_dirs_ * q;
  }
  for (std::size_t i = 0; i < d_.legs.size(); ++i) {
    const Leg& l = d_.legs[i];
    out[ns + static_cast<int>(i)] = (t + R * l.joint - c - l.pivot).norm() - home_length_[i];
  }
  return out;
}

void ExactModel::evaluate(const Pose& pose, ActuatorVector& strokes, Jacobian& J) const {
  const double tz = d_.free_rotations[2] ? pose.theta_z : 0.0;
  const double tx = d_.free_rotations[0] ? pose.theta_x : 0.0;
  const double ty = d_.free_rotations[1] ? pose.theta_y : 0.0;
  const RotationXYZ rot = rotation_xyz_with_derivatives(tx, ty, tz);
  const Eigen::Matrix3d* dR[3] = {&rot.dR_dx, &rot.dR_dy, &rot.dR_dz};
  const Eigen::Matrix3d* dRfree[3] = {nullptr, nullptr, nullptr};
  int nrot = 0;
  for (int i = 0; i < 3; ++i)
    if (d_.free_rotations[i]) dRfree[nrot++] = dR[i];

  const Eigen::Vector3d t = pose.position();
  const int ns = static_cast<int>(d_.stages.size());
  strokes.resize(n_);
  J.resize(n_, n_);

  // Carriage position c and its derivative dc (3 × n) through the guides: G·(t + R·g) − g_home = G·U·q.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::ColMajor, 3, kMaxAxes> dc(3, n_);
  dc.setZero();
  if (ns > 0) {
    Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, 3, 1> w(ns);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 3, kMaxAxes> dw(ns, n_);
    dw.setZero();
    for (int g = 0; g < ns; ++g) {
      const Guide& gd = d_.guides[g];
      w[g] = t[gd.axis] + rot.R.row(gd.axis).dot(gd.point) - guide_home_[g];
      dw(g, gd.axis) = 1.0;
      for (int k = 0; k < nrot; ++k) dw(g, 3 + k) = dRfree[k]->row(gd.axis).dot(gd.point);
    }
    const auto q = (guide_solve_ * w).eval();
    const auto dq = (guide_solve_ * dw).eval();
    strokes.head(ns) = q;
    J.topRows(ns) = dq;
    c = stage_dirs_ * q;
    dc = stage_dirs_ * dq;
  }
  // Legs: s = |v| − L0 with v = t + R·b − c − p; ∂s/∂pose = v̂ᵀ·(∂(t + R·b)/∂pose − ∂c/∂pose).
  for (std::size_t i = 0; i < d_.legs.size(); ++i) {
    const Leg& l = d_.legs[i];
    const int row = ns + static_cast<int>(i);
    const Eigen::Vector3d v = t + rot.R * l.joint - c - l.pivot;
    const double len = v.norm();
    const Eigen::Vector3d u = v / len;
    strokes[row] = len - home_length_[i];
    for (int k = 0; k < 3; ++k) J(row, k) = u[k] - u.dot(dc.col(k));
    for (int k = 0; k < nrot; ++k) J(row, 3 + k) = u.dot(*dRfree[k] * l.joint) - u.dot(dc.col(3 + k));
  }
}

Jacobian ExactModel::jacobian(const Pose& pose) const {
  ActuatorVector s;
  Jacobian J;
  evaluate(pose, s, J);
  return J;
}

ForwardSolution ExactModel::solve(const ActuatorVector& target, const Pose& initial,
                                  const SolverOptions& options) const {
  if (target.size() != n_)
    throw InputError(fmt::format("mechanism '{}' has {} actuators, {} strokes were given", d_.name, n_, target.size()));
  ForwardSolution out;
  PoseVector p = to_vector(initial);
  ActuatorVector s;
  Jacobian J;
  evaluate(from_vector(p), s, J);
  ActuatorVector r = s - target;
  double res = max_abs(r);
  while (!(res <= options.tolerance) && out.iterations < options.max_iterations) {
    const PoseVector dp = J.partialPivLu().solve(-r);
    if (!dp.allFinite()) break;
    // Full Newton step, halved while it does not reduce the residual (never needed near the alignment
    // position; it keeps a far start from diverging).
    bool accepted = false;
    double step = 1.0;
    for (int h = 0; h < 12 && !accepted; ++h, step *= 0.5) {
      const PoseVector trial = p + step * dp;
      ActuatorVector s_try;
      Jacobian J_try;
      evaluate(from_vector(trial), s_try, J_try);
      const ActuatorVector r_try = s_try - target;
      const double res_try = max_abs(r_try);
      if (res_try < res) {
        p = trial;
        J = J_try;
        r = r_try;
        res = res_try;
        accepted = true;
      }
    }
    ++out.iterations;
    if (!accepted) break;
  }
  out.pose = from_vector(p);
  out.residual = res;
  out.converged = res <= options.tolerance;
  return out;
}

}  // namespace dishmotion::subreflector
