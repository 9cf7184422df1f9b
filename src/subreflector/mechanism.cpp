#include "dishmotion/subreflector/mechanism.hpp"

#include <fmt/format.h>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "../core/vector_trig.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/core/rotation.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::subreflector {
namespace {

constexpr Dof kRotationDofs[3] = {Dof::kThetaX, Dof::kThetaY, Dof::kThetaZ};

[[noreturn]] void invalid(const MechanismDescription& d, std::string_view part, const std::string& what) {
  d.origin.fail(part, fmt::format("mechanism '{}': {}", d.name, what));
}

}  // namespace

ExactModel::ExactModel(MechanismDescription description) : d_(std::move(description)) {
  const int n_rot = static_cast<int>(d_.free_rotations[0]) + d_.free_rotations[1] + d_.free_rotations[2];
  const int n_stages = static_cast<int>(d_.stages.size());
  const int n_guides = static_cast<int>(d_.guides.size());
  const int n_legs = static_cast<int>(d_.legs.size());
  n_ = 3 + n_rot;
  if (n_stages != n_guides)
    invalid(d_, "",
            fmt::format("{} prismatic stages but {} guides: each stage must be matched by a guide that "
                        "holds one coordinate of the mirror relative to the carriage",
                        n_stages, n_guides));
  if (n_guides > 3) invalid(d_, "", fmt::format("{} guides: at most 3 (x, y, z)", n_guides));
  if (n_legs != 3 - n_guides + n_rot)
    invalid(d_, "",
            fmt::format("{} legs, but {} free pose coordinates (3 positions + {} rotations) less {} "
                        "guided ones need {} legs",
                        n_legs, n_, n_rot, n_guides, 3 - n_guides + n_rot));

  for (const auto& s : d_.stages) {
    if (!s.direction.allFinite() || std::abs(s.direction.norm() - 1.0) > 1e-9)
      invalid(
          d_, "stage:" + s.name,
          fmt::format("stage '{}': direction must be a unit vector (norm {})", s.name, s.direction.norm()));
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
      if (axis < 0 || axis > 2)
        invalid(d_, "guide:" + std::to_string(g + 1),
                fmt::format("guide {}: axis {} is not x, y or z", g + 1, axis));
      gu.row(g) = stage_dirs_.row(axis);
      guide_home_.push_back(d_.guides[g].point[axis]);
    }
    const Eigen::FullPivLU<decltype(gu)> lu(gu);
    if (!lu.isInvertible() || std::abs(gu.determinant()) < 1e-9)
      invalid(d_, "",
              "the stages cannot move the carriage along the guided coordinates (stage directions "
              "projected on the guided axes are singular)");
    guide_solve_ = lu.inverse();
  }
  for (int axis = 0; axis < 3; ++axis) {
    bool guided = false;
    for (const auto& g : d_.guides) guided = guided || g.axis == axis;
    if (!guided) unguided_axes_.push_back(axis);
  }
  for (const auto& l : d_.legs) {
    const double len = (l.joint - l.pivot).norm();
    if (!(len > 1e-6))
      invalid(d_, "leg:" + l.name, fmt::format("leg '{}': pivot and joint coincide", l.name));
    home_length_.push_back(len);
  }
  if (n_ > kMaxActuators) invalid(d_, "", fmt::format("{} axes: at most {}", n_, kMaxActuators));
  const Jacobian j0 = jacobian(Pose{});
  const Eigen::MatrixXd j0d = j0;
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(j0d);
  const auto& sv = svd.singularValues();
  if (!(sv[sv.size() - 1] > 1e-9 * sv[0]))
    invalid(d_, "",
            "singular in the alignment position: the legs and guides do not fix every free coordinate");
  home_inverse_ = Eigen::MatrixXd(j0d.inverse());

  // The batch kernel's flat constants.
  for (int k = 0; k < n_stages && k < 3; ++k)
    for (int a = 0; a < 3; ++a) flat_.dir[k][a] = stage_dirs_(a, k);
  for (int g = 0; g < n_guides && g < 3; ++g) {
    flat_.guide_axis[g] = d_.guides[static_cast<std::size_t>(g)].axis;
    for (int a = 0; a < 3; ++a) flat_.guide_point[g][a] = d_.guides[static_cast<std::size_t>(g)].point[a];
    flat_.guide_home[g] = guide_home_[static_cast<std::size_t>(g)];
    for (int k = 0; k < n_stages && k < 3; ++k) flat_.solve[k][g] = guide_solve_(k, g);
  }
  for (int l = 0; l < n_legs && l < 6; ++l) {
    const Leg& leg = d_.legs[static_cast<std::size_t>(l)];
    for (int a = 0; a < 3; ++a) flat_.joint[l][a] = leg.joint[a], flat_.pivot[l][a] = leg.pivot[a];
    flat_.home[l] = home_length_[static_cast<std::size_t>(l)];
  }
}

template <int NS, int NL, bool RZ>
void ExactModel::batch(const double* poses, std::size_t count, double* strokes) const {
  constexpr int N = RZ ? 6 : 5;
  constexpr std::size_t kBlock = 128;
  const Flat& f = flat_;
  // sin and cos of the block's angles first, many at a time (vector_trig.hpp: 4 ulp, ~1e-16 relative).
  double ang[3][kBlock], sn[3][kBlock], cs[3][kBlock];
  for (std::size_t b = 0; b < count; b += kBlock) {
    const std::size_t m = std::min(kBlock, count - b);
    for (int r = 0; r < (RZ ? 3 : 2); ++r) {
      for (std::size_t i = 0; i < m; ++i) ang[r][i] = poses[(b + i) * N + 3 + static_cast<std::size_t>(r)];
      detail::sin_cos_many(ang[r], sn[r], cs[r], m);
    }
    for (std::size_t i = 0; i < m; ++i) {
      const double* p = poses + (b + i) * N;
      double* s = strokes + (b + i) * (NS + NL);
      const double sx = sn[0][i], cx = cs[0][i], sy = sn[1][i], cy = cs[1][i];
      // R = Rx·Ry (·Rz), the project's convention (rotation.hpp).
      double R[3][3] = {{cy, 0.0, sy}, {sx * sy, cx, -sx * cy}, {-cx * sy, sx, cx * cy}};
      if constexpr (RZ) {
        const double sz = sn[2][i], cz = cs[2][i];
        for (auto& row : R) {
          const double r0 = row[0], r1 = row[1];
          row[0] = r0 * cz + r1 * sz;
          row[1] = -r0 * sz + r1 * cz;
        }
      }
      const double t[3] = {p[0], p[1], p[2]};
      double c[3] = {0.0, 0.0, 0.0};
      if constexpr (NS > 0) {
        double w[NS];
        for (int g = 0; g < NS; ++g) {
          const int a = f.guide_axis[g];
          w[g] = t[a] + R[a][0] * f.guide_point[g][0] + R[a][1] * f.guide_point[g][1] +
                 R[a][2] * f.guide_point[g][2] - f.guide_home[g];
        }
        for (int k = 0; k < NS; ++k) {
          double q = 0.0;
          for (int g = 0; g < NS; ++g) q += f.solve[k][g] * w[g];
          s[k] = q;
          for (int a = 0; a < 3; ++a) c[a] += q * f.dir[k][a];
        }
      }
      for (int l = 0; l < NL; ++l) {
        const double* j = f.joint[l];
        double sq = 0.0;
        for (int a = 0; a < 3; ++a) {
          const double v = t[a] + R[a][0] * j[0] + R[a][1] * j[1] + R[a][2] * j[2] - c[a] - f.pivot[l][a];
          sq += v * v;
        }
        s[NS + l] = std::sqrt(sq) - f.home[l];
      }
    }
  }
}

void ExactModel::strokes_many(const double* poses, std::size_t count, double* out) const {
  const int ns = static_cast<int>(d_.stages.size()), nl = static_cast<int>(d_.legs.size());
  const bool rz = d_.free_rotations[2], rxy = d_.free_rotations[0] && d_.free_rotations[1];
  if (rxy && !rz && ns == 2 && nl == 3) return batch<2, 3, false>(poses, count, out);
  if (rxy && rz && ns == 0 && nl == 6) return batch<0, 6, true>(poses, count, out);
  for (std::size_t i = 0; i < count; ++i) {
    PoseVector v(n_);
    for (int k = 0; k < n_; ++k) v[k] = poses[i * static_cast<std::size_t>(n_) + static_cast<std::size_t>(k)];
    const ActuatorVector a = strokes(from_vector(v));
    for (int k = 0; k < n_; ++k) out[i * static_cast<std::size_t>(n_) + static_cast<std::size_t>(k)] = a[k];
  }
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

template <int N>
void ExactModel::kernel(const double* pv, double* s_out, double* J_out) const {
  using VecN = Eigen::Matrix<double, N, 1>;
  // Rotation R = Rx·Ry·Rz and its derivatives along the free rotations only.
  double ang[3] = {0.0, 0.0, 0.0};
  int free_index[3] = {-1, -1, -1};
  for (int i = 0, k = 3; i < 3; ++i)
    if (d_.free_rotations[i]) {
      free_index[i] = k;
      ang[i] = pv[k++];
    }
  const double sx = std::sin(ang[0]), cx = std::cos(ang[0]);
  const double sy = std::sin(ang[1]), cy = std::cos(ang[1]);
  Eigen::Matrix3d X, Y, dX, dY;
  X << 1, 0, 0, 0, cx, -sx, 0, sx, cx;
  Y << cy, 0, sy, 0, 1, 0, -sy, 0, cy;
  dX << 0, 0, 0, 0, -sx, -cx, 0, cx, -sx;
  dY << -sy, 0, cy, 0, 0, 0, -cy, 0, -sy;
  // R = X·Y written out: building it from the product made the compiler store X and Y as scalars and reload
  // them as pairs, a store-forwarding stall that cost a fifth of the kernel.
  Eigen::Matrix3d R;
  R << cy, 0.0, sy, sx * sy, cx, -sx * cy, -cx * sy, sx, cx * cy;
  Eigen::Matrix3d dR[3];
  const bool want_j = J_out != nullptr;
  if (d_.free_rotations[2]) {
    const double sz = std::sin(ang[2]), cz = std::cos(ang[2]);
    Eigen::Matrix3d Z, dZ;
    Z << cz, -sz, 0, sz, cz, 0, 0, 0, 1;
    dZ << -sz, -cz, 0, cz, -sz, 0, 0, 0, 0;
    if (want_j) {
      dR[0] = dX * Y * Z;
      dR[1] = X * dY * Z;
      dR[2] = R * dZ;
    }
    R = R * Z;
  } else if (want_j) {
    dR[0] = dX * Y;
    dR[1] = X * dY;
  }
  const Eigen::Vector3d t(pv[0], pv[1], pv[2]);
  const int ns = static_cast<int>(d_.stages.size());
  Eigen::Map<VecN> s(s_out);
  Eigen::Map<Eigen::Matrix<double, N, N>> J(J_out ? J_out : s_out, N, N);  // used only if want_j

  // Carriage c and ∂c/∂p through the guides: G·(t + R·g) − g_home = G·U·q.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 3, N> dc = Eigen::Matrix<double, 3, N>::Zero();
  if (ns > 0) {
    double w[3] = {0, 0, 0};
    Eigen::Matrix<double, 3, N> dw = Eigen::Matrix<double, 3, N>::Zero();
    for (int g = 0; g < ns; ++g) {
      const Guide& gd = d_.guides[g];
      w[g] = t[gd.axis] + R.row(gd.axis).dot(gd.point) - guide_home_[g];
      if (want_j) {
        dw(g, gd.axis) = 1.0;
        for (int i = 0; i < 3; ++i)
          if (free_index[i] >= 0) dw(g, free_index[i]) = dR[i].row(gd.axis).dot(gd.point);
      }
    }
    for (int k = 0; k < ns; ++k) {
      double q = 0.0;
      for (int g = 0; g < ns; ++g) q += guide_solve_(k, g) * w[g];
      s[k] = q;
      c += q * stage_dirs_.col(k);
      if (want_j) {
        Eigen::Matrix<double, 1, N> dq = Eigen::Matrix<double, 1, N>::Zero();
        for (int g = 0; g < ns; ++g) dq += guide_solve_(k, g) * dw.row(g);
        J.row(k) = dq;
        dc += stage_dirs_.col(k) * dq;
      }
    }
  }
  // Legs: s = |v| − L0 with v = t + R·b − c − p; ∂s/∂pose = v̂ᵀ·(∂(t + R·b)/∂pose − ∂c/∂pose).
  for (std::size_t i = 0; i < d_.legs.size(); ++i) {
    const Leg& l = d_.legs[i];
    const int row = ns + static_cast<int>(i);
    const Eigen::Vector3d v = t + R * l.joint - c - l.pivot;
    const double len = v.norm();
    s[row] = len - home_length_[i];
    if (want_j) {
      const Eigen::Vector3d u = v / len;
      Eigen::Matrix<double, 1, N> jr = u.transpose() * (-dc);
      jr(0) += u.x();
      jr(1) += u.y();
      jr(2) += u.z();
      for (int k = 0; k < 3; ++k)
        if (free_index[k] >= 0) jr(free_index[k]) += u.dot(dR[k] * l.joint);
      J.row(row) = jr;
    }
  }
}

namespace {
// Calls f.template operator()<N>() for the model's N (3 to 6 free coordinates).
template <class F>
decltype(auto) dispatch(int n, F&& f) {
  switch (n) {
    case 3:
      return f.template operator()<3>();
    case 4:
      return f.template operator()<4>();
    case 5:
      return f.template operator()<5>();
    default:
      return f.template operator()<6>();
  }
}
}  // namespace

ActuatorVector ExactModel::strokes(const Pose& pose) const {
  ActuatorVector out(n_);
  const PoseVector p = to_vector(pose);
  dispatch(n_, [&]<int N>() { kernel<N>(p.data(), out.data(), nullptr); });
  return out;
}

void ExactModel::evaluate(const Pose& pose, ActuatorVector& strokes, Jacobian& J) const {
  strokes.resize(n_);
  J.resize(n_, n_);
  const PoseVector p = to_vector(pose);
  dispatch(n_, [&]<int N>() {
    Eigen::Matrix<double, N, N> Jn;
    kernel<N>(p.data(), strokes.data(), Jn.data());
    J = Jn;
  });
}

Jacobian ExactModel::jacobian(const Pose& pose) const {
  ActuatorVector s;
  Jacobian J;
  evaluate(pose, s, J);
  return J;
}

template <int M>
void ExactModel::leg_kernel(const double* u, const Eigen::Vector3d& c, double* s_out, double* J_out) const {
  const int nu = static_cast<int>(unguided_axes_.size());
  double ang[3] = {0.0, 0.0, 0.0};
  int free_index[3] = {-1, -1, -1};
  for (int i = 0, k = nu; i < 3; ++i)
    if (d_.free_rotations[i]) {
      free_index[i] = k;
      ang[i] = u[k++];
    }
  const double sx = std::sin(ang[0]), cx = std::cos(ang[0]);
  const double sy = std::sin(ang[1]), cy = std::cos(ang[1]);
  Eigen::Matrix3d X, Y;
  X << 1, 0, 0, 0, cx, -sx, 0, sx, cx;
  Y << cy, 0, sy, 0, 1, 0, -sy, 0, cy;
  Eigen::Matrix3d R = X * Y;
  Eigen::Matrix3d dR[3];
  const bool want_j = J_out != nullptr;
  if (want_j) {
    Eigen::Matrix3d dX, dY;
    dX << 0, 0, 0, 0, -sx, -cx, 0, cx, -sx;
    dY << -sy, 0, cy, 0, 0, 0, -cy, 0, -sy;
    dR[0] = dX * Y;
    dR[1] = X * dY;
  }
  if (d_.free_rotations[2]) {
    const double sz = std::sin(ang[2]), cz = std::cos(ang[2]);
    Eigen::Matrix3d Z;
    Z << cz, -sz, 0, sz, cz, 0, 0, 0, 1;
    if (want_j) {
      Eigen::Matrix3d dZ;
      dZ << -sz, -cz, 0, cz, -sz, 0, 0, 0, 0;
      dR[0] = dR[0] * Z;
      dR[1] = dR[1] * Z;
      dR[2] = R * dZ;
    }
    R = R * Z;
  }
  // Position: unguided coordinates are unknowns; guided ones follow from the guides:
  // t_a = c_a + g_home − (R·g)_a, so ∂t_a/∂θ = −(∂R/∂θ·g)_a.
  Eigen::Vector3d t;
  Eigen::Matrix<double, 3, M> dt = Eigen::Matrix<double, 3, M>::Zero();
  for (int k = 0; k < nu; ++k) {
    t[unguided_axes_[k]] = u[k];
    dt(unguided_axes_[k], k) = 1.0;
  }
  for (std::size_t g = 0; g < d_.guides.size(); ++g) {
    const Guide& gd = d_.guides[g];
    t[gd.axis] = c[gd.axis] + guide_home_[g] - R.row(gd.axis).dot(gd.point);
    if (want_j)
      for (int i = 0; i < 3; ++i)
        if (free_index[i] >= 0) dt(gd.axis, free_index[i]) = -dR[i].row(gd.axis).dot(gd.point);
  }
  Eigen::Map<Eigen::Matrix<double, M, 1>> s(s_out);
  Eigen::Map<Eigen::Matrix<double, M, M>> J(J_out ? J_out : s_out, M, M);
  for (int i = 0; i < M; ++i) {
    const Leg& l = d_.legs[static_cast<std::size_t>(i)];
    const Eigen::Vector3d v = t + R * l.joint - c - l.pivot;
    const double len = v.norm();
    s[i] = len - home_length_[static_cast<std::size_t>(i)];
    if (want_j) {
      const Eigen::Vector3d e = v / len;
      Eigen::Matrix<double, 1, M> jr = e.transpose() * dt;
      for (int k = 0; k < 3; ++k)
        if (free_index[k] >= 0) jr(free_index[k]) += e.dot(dR[k] * l.joint);
      J.row(i) = jr;
    }
  }
}

template <int M>
ForwardSolution ExactModel::solve_m(const ActuatorVector& target, const Pose& initial,
                                    const SolverOptions& options) const {
  using VecM = Eigen::Matrix<double, M, 1>;
  using MatM = Eigen::Matrix<double, M, M>;
  const int ns = static_cast<int>(d_.stages.size());
  const int nu = static_cast<int>(unguided_axes_.size());
  // The stages are given: the carriage is known.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int k = 0; k < ns; ++k) c += target[k] * stage_dirs_.col(k);
  const VecM legs = target.tail(M);

  // Start: the given pose, or from the alignment position the first Newton step of the full system, whose
  // Jacobian there is precomputed (the strokes are zero there, so the step is J⁻¹·strokes).
  ForwardSolution out;
  const PoseVector p0 = to_vector(initial);
  PoseVector start = p0;
  if (p0.isZero(0.0)) {
    start = home_inverse_ * target;
    out.iterations = 1;
  }
  VecM u;
  for (int k = 0; k < nu; ++k) u[k] = start[unguided_axes_[k]];
  for (int k = 0; k < M - nu; ++k) u[nu + k] = start[3 + k];

  VecM s, r;
  MatM J;
  leg_kernel<M>(u.data(), c, s.data(), J.data());
  r = s - legs;
  double res = r.cwiseAbs().maxCoeff();
  while (!(res <= options.tolerance) && out.iterations < options.max_iterations) {
    const VecM du = J.partialPivLu().solve(-r);
    if (!du.allFinite()) break;
    // Full Newton step, halved while it does not reduce the residual (never needed near the alignment
    // position; it keeps a far start from diverging).
    bool accepted = false;
    double step = 1.0;
    for (int h = 0; h < 12 && !accepted; ++h, step *= 0.5) {
      const VecM trial = u + step * du;
      VecM s_try;
      MatM J_try;
      leg_kernel<M>(trial.data(), c, s_try.data(), J_try.data());
      const VecM r_try = s_try - legs;
      const double res_try = r_try.cwiseAbs().maxCoeff();
      if (res_try < res) {
        u = trial;
        J = J_try;
        r = r_try;
        res = res_try;
        accepted = true;
      }
    }
    ++out.iterations;
    if (!accepted) break;
  }
  // The pose: unknowns, plus the guided coordinates from the guides.
  Pose pose;
  for (int k = 0; k < nu; ++k) pose[static_cast<Dof>(unguided_axes_[k])] = u[k];
  for (int k = 0; k < M - nu; ++k) pose[dofs_[static_cast<std::size_t>(3 + k)]] = u[nu + k];
  if (!d_.guides.empty()) {
    const Eigen::Matrix3d R = rotation_xyz(pose.theta_x, pose.theta_y, pose.theta_z);
    for (std::size_t g = 0; g < d_.guides.size(); ++g) {
      const Guide& gd = d_.guides[g];
      pose[static_cast<Dof>(gd.axis)] = c[gd.axis] + guide_home_[g] - R.row(gd.axis).dot(gd.point);
    }
  }
  out.pose = pose;
  out.residual = res;
  out.converged = res <= options.tolerance;
  return out;
}

void check(const SolverOptions& o) {
  if (!(o.tolerance > 0 && o.tolerance <= 1e-3))
    throw InputError(
        fmt::format("solver tolerance = {} mm: must lie in (0, 1] mm", units::m_to_mm(o.tolerance)));
  if (o.max_iterations < 1 || o.max_iterations > 1000)
    throw InputError(fmt::format("solver iterations = {}: must lie in [1, 1000]", o.max_iterations));
}

ForwardSolution ExactModel::solve(const ActuatorVector& target, const Pose& initial,
                                  const SolverOptions& options) const {
  check(options);
  if (target.size() != n_)
    throw InputError(
        fmt::format("mechanism '{}' has {} actuators, {} strokes were given", d_.name, n_, target.size()));
  switch (d_.legs.size()) {
    case 1:
      return solve_m<1>(target, initial, options);
    case 2:
      return solve_m<2>(target, initial, options);
    case 3:
      return solve_m<3>(target, initial, options);
    case 4:
      return solve_m<4>(target, initial, options);
    case 5:
      return solve_m<5>(target, initial, options);
    default:
      return solve_m<6>(target, initial, options);
  }
}

}  // namespace dishmotion::subreflector
