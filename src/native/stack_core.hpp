// The task stack's closed forms (opspace.control.stack.TaskStack._step_one, _step_two): step
// 1's equality-constrained least squares under bounds by the null-space method with its
// primal active-set passes (its readable reference: tests/stack_reference.py), step 2's
// weighted problem by the dual active-set method (dual_active_set.hpp) and the null-space
// method on its factor, the lower levels' normalised cost (TaskStack._lower_cost) and the
// joint limits' acceleration bounds (JointLimits.bounds; at order 3 its acceleration targets
// and jerk bounds; tests/joint_limits_reference.py's operations in their order). Eigen only.
#pragma once

#include <Eigen/Dense>

#include "dual_active_set.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace opspace_native {

using SVec = Eigen::VectorXd;
using SMat = Eigen::MatrixXd;

/// Step 1's outcome, as TaskStack._step_one returns it (an array, None, INFEASIBLE).
enum StepOneStatus { STEP1_QP = 0, STEP1_SOLVED = 1, STEP1_INFEASIBLE = 2 };

struct StackCore {
  int n = 0;
  int passes = 4;               // TaskStack.ACTIVE_SET_PASSES
  double kkt_tol = 1e-9;        // TaskStack.KKT_TOL
  double infeasible_margin = 1e-6;  // TaskStack.INFEASIBLE_MARGIN

  /// The lower levels' cost (H, g) = (sum w A^T A, -sum w A^T b) / max diag (TaskStack.
  /// _lower_cost); A (r, n), b (r,), w (r,) the rows' weights.
  static void lower_cost(const SMat &A, const SVec &b, const SVec &w, SMat &H, SVec &g) {
    const SMat wA = w.asDiagonal() * A;
    H.noalias() = A.transpose() * wA;
    g.noalias() = -(wA.transpose() * b);
    double scale = H.diagonal().maxCoeff();
    if (!(scale > 0.0 && std::isfinite(scale))) scale = 1.0;
    H /= scale;
    g /= scale;
  }

  /// _factor_solve: v = vp + Q2 w, w the least-squares solution of F Q2 w = f - F vp by a
  /// Householder QR of [F Q2, f - F vp]; false where TaskStack returns None.
  static bool factor_solve(const SMat &F, const SVec &f, const SVec &vp,
                           const Eigen::Ref<const SMat> &Q2, SVec &v) {
    const Eigen::Index k2 = Q2.cols();
    v = vp;
    if (k2) {
      if (F.rows() < k2) return false;
      SMat aug(F.rows(), k2 + 1);
      aug.leftCols(k2).noalias() = F * Q2;
      aug.col(k2) = f - F * vp;
      Eigen::HouseholderQR<SMat> qr(aug);
      const SMat &Rf = qr.matrixQR();
      if (!Rf.allFinite()) return false;
      const SVec d = Rf.diagonal().head(k2).cwiseAbs();
      if (d.minCoeff() <= 1e-14 * d.maxCoeff()) return false;
      const SVec w = Rf.topLeftCorner(k2, k2).triangularView<Eigen::Upper>().solve(
          SVec(Rf.col(k2).head(k2)));
      v.noalias() += Q2 * w;
    }
    return v.allFinite();
  }

  /// _null_space_solve: the minimiser of 1/2 v^T H v + g^T v (no H: 1/2 ||v||^2; F: the
  /// least squares 1/2 ||F v - f||^2 on its factor) subject to E v = e on E^T = Q [R; 0];
  /// false where TaskStack returns None.
  bool null_space_solve(const SMat *H, const SVec *g, const SMat *F, const SVec *f,
                        const SMat &E, const SVec &e, SVec &v, SMat &Q, SMat &R) const {
    const int k = static_cast<int>(e.size());
    if (k > n) return false;
    if (k == 0) {  // no equalities (step 2 without constraints or active bounds)
      if (F == nullptr) return false;
      Q = SMat::Identity(n, n);
      R.resize(0, 0);
      return factor_solve(*F, *f, SVec::Zero(n), Q, v);
    }
    Eigen::HouseholderQR<SMat> qr(E.transpose());
    R = qr.matrixQR().topLeftCorner(k, k).triangularView<Eigen::Upper>();
    const SVec d = R.diagonal().cwiseAbs();
    if (k > 0 && d.minCoeff() <= 1e-12 * d.maxCoeff()) return false;
    Q = qr.householderQ() * SMat::Identity(n, n);
    // R^T y = e, v_p = Q1 y
    const SVec y = R.transpose().triangularView<Eigen::Lower>().solve(e);
    SVec vp = Q.leftCols(k) * y;
    if (F != nullptr) return factor_solve(*F, *f, vp, Q.rightCols(n - k), v);
    if (k < n && H != nullptr) {
      const auto Q2 = Q.rightCols(n - k);
      const SMat Hr = Q2.transpose() * (*H) * Q2;
      const SVec rhs = -(Q2.transpose() * ((*H) * vp + *g));
      Eigen::PartialPivLU<SMat> lu(Hr);
      // dgesv's info != 0: an exactly singular pivot
      const SMat &LU = lu.matrixLU();
      for (int i = 0; i < LU.rows(); ++i)
        if (LU(i, i) == 0.0) return false;
      v = vp + Q2 * lu.solve(rhs);
    } else {
      v = vp;
    }
    return v.allFinite();
  }

  /// _line: the bounds along the equalities' line v + t z. ``binding``: the bound at the
  /// end of [lo, hi] nearest t = 0 (as +-(joint + 1), + upper, - lower) where 0 is outside
  /// it and lo <= hi, else 0; ``stuck``: a joint not moving along it leaves a bound.
  struct Line {
    double lo, hi, z_lo, z_hi;
    int binding;
    bool stuck;
  };
  Line line(const SVec &v, const SVec &z, const SVec &lb, const SVec &ub) const {
    const double margin = infeasible_margin * (1.0 + v.cwiseAbs().maxCoeff());
    Line L{-std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
           1.0, 1.0, 0, false};
    int b_lo = 0, b_hi = 0;
    for (int i = 0; i < n; ++i) {
      const double zi = z[i];
      if (std::abs(zi) <= 1e-12) {
        L.stuck = L.stuck || lb[i] - v[i] > margin || v[i] - ub[i] > margin;
        continue;
      }
      double a = (lb[i] - v[i]) / zi, b = (ub[i] - v[i]) / zi;
      int side_a = -(i + 1), side_b = i + 1;
      if (zi < 0) { std::swap(a, b); std::swap(side_a, side_b); }
      if (a > L.lo) { L.lo = a; L.z_lo = std::abs(zi); b_lo = side_a; }
      if (b < L.hi) { L.hi = b; L.z_hi = std::abs(zi); b_hi = side_b; }
    }
    if (!L.stuck && L.lo <= L.hi) L.binding = L.lo > 0.0 ? b_lo : (L.hi < 0.0 ? b_hi : 0);
    return L;
  }

  /// _line_infeasible: no point v + t z of the equalities' line meets the bounds.
  bool line_infeasible(const SVec &v, const Line &L) const {
    const double margin = infeasible_margin * (1.0 + v.cwiseAbs().maxCoeff());
    return L.stuck || (L.lo > L.hi && (L.lo - L.hi) * L.z_lo * L.z_hi / (L.z_lo + L.z_hi) > margin);
  }

  /// One pass of _equality_optimum: v solving the equalities with the bounds in ``active``
  /// held (+-(joint + 1)), each held bound exactly on its value; Q, R the QR of the rows.
  /// False where the pass is rank deficient or not finite, or the rows E v = e are not met
  /// to kkt_tol (relative to 1 + max|E| max|v|).
  bool solve_on(const SMat *H, const SVec *g, const SMat *F, const SVec *f, const SMat &E,
                const SVec &e, const SVec *lb, const SVec *ub, const std::vector<int> &active,
                SVec &v, SMat &Q, SMat &R) const {
    const int k0 = static_cast<int>(e.size()), na = static_cast<int>(active.size());
    SMat Ea(k0 + na, n);
    SVec ea(k0 + na), val(na);
    Ea.topRows(k0) = E;
    ea.head(k0) = e;
    for (int j = 0; j < na; ++j) {
      const int i = std::abs(active[j]) - 1;
      val[j] = active[j] < 0 ? (*lb)[i] : (*ub)[i];
      Ea.row(k0 + j).setZero();
      Ea(k0 + j, i) = 1.0;
      ea[k0 + j] = val[j];
    }
    if (!null_space_solve(H, g, F, f, Ea, ea, v, Q, R)) return false;
    for (int j = 0; j < na; ++j) v[std::abs(active[j]) - 1] = val[j];
    if (!k0) return true;
    const double scale = 1.0 + E.cwiseAbs().maxCoeff() * v.cwiseAbs().maxCoeff();
    return (E * v - e).cwiseAbs().maxCoeff() <= kkt_tol * scale;
  }

  /// _equality_optimum. ``active`` gets the bounds held at the answer as +-(joint + 1)
  /// (+ upper, - lower), in the order they became active. F, f (then H, g null): the
  /// factored cost 1/2 ||F v - f||^2 of step 2 (TaskStack._step_two); E may have no rows.
  int equality_optimum(const SMat *H, const SVec *g, const SMat &E, const SVec &e,
                       const SVec *lb, const SVec *ub, SVec &v, std::vector<int> &active,
                       const SMat *F = nullptr, const SVec *f = nullptr,
                       const std::vector<int> *warm = nullptr) const {
    active.clear();
    if (warm != nullptr) active = *warm;
    const int k0 = static_cast<int>(e.size());
    if (k0 > n || !E.allFinite() || !e.allFinite()) return STEP1_QP;
    if (lb != nullptr) {
      for (int i = 0; i < n; ++i)
        if (!((*lb)[i] <= (*ub)[i])) return STEP1_QP;  // also for a NaN bound
    }
    SMat Q, R;
    for (int pass = 0; pass <= passes; ++pass) {
      const int na = static_cast<int>(active.size());
      if (!solve_on(H, g, F, f, E, e, lb, ub, active, v, Q, R)) return STEP1_QP;
      if (lb == nullptr) { active.clear(); return STEP1_SOLVED; }
      // the worst violated bound (np.argmax: the first of equal maxima)
      int worst = 0;
      double wv = -std::numeric_limits<double>::infinity();
      bool below_worst = false;
      for (int i = 0; i < n; ++i) {
        const double below = (*lb)[i] - v[i], above = v[i] - (*ub)[i];
        const double m = std::max(below, above);
        if (m > wv) { wv = m; worst = i; below_worst = below > 0.0; }
      }
      if (wv > 0.0) {
        if (na == 0 && n - k0 == 1) {  // one degree of freedom: the line's interval
          const Line L = line(v, Q.col(k0), *lb, *ub);
          if (line_infeasible(v, L)) return STEP1_INFEASIBLE;
          if (L.binding != 0) {  // the bound that ends it nearest v: active
            active.push_back(L.binding);
            continue;
          }
        }
        active.push_back(below_worst ? -(worst + 1) : worst + 1);
        continue;
      }
      if (na == 0) return STEP1_SOLVED;
      // multipliers of Ea^T nu = -(H v + g): a lower bound's <= 0, an upper's >= 0
      const SVec r = F != nullptr ? SVec(-(F->transpose() * ((*F) * v - *f)))
                     : H == nullptr ? SVec(-v) : SVec(-((*H) * v + *g));
      const int k = k0 + na;
      const SVec rhs = Q.leftCols(k).transpose() * r;
      const SVec nu = R.triangularView<Eigen::Upper>().solve(rhs);
      if (!nu.allFinite()) return STEP1_QP;
      const double tol = 1e-12 * (1.0 + r.cwiseAbs().maxCoeff());
      int bad = 0;
      double mu_bad = std::numeric_limits<double>::infinity();
      for (int j = 0; j < na; ++j) {
        const double mu = nu[k0 + j] * (active[j] < 0 ? -1.0 : 1.0);
        if (mu < mu_bad) { mu_bad = mu; bad = j; }
      }
      if (mu_bad >= -tol) return STEP1_SOLVED;
      active.erase(active.begin() + bad);
    }
    active.clear();
    return STEP1_QP;
  }

  /// Step 2 (TaskStack._step_two): min 1/2 ||F v - f||^2 subject to E v = e and the bounds.
  /// The active set from the dual method (dual_active_set.hpp), whose multipliers are never
  /// negative by construction; the answer solved on that set from F's rows (solve_on) and
  /// taken where it meets the rows and every other bound (to 1e-12 (1 + max|v|), then on
  /// it). The multipliers are not recomputed from v: the gradient F^T (F v - f) carries a
  /// rounding of eps |F|^T |F| |v|, with the 1e10 weight far above the multipliers (~1e-3)
  /// of the light task's bounds. Where rounding left the set one change off,
  /// equality_optimum's passes continue from it. STEP1_QP where neither finds an answer, or
  /// the dual method proves the constraints and bounds contradict (the QP chain relaxes).
  int weighted_optimum(const SMat &F, const SVec &f, const SMat &E, const SVec &e,
                       const SVec *lb, const SVec *ub, SVec &v, std::vector<int> &active) const {
    std::vector<int> set;
    active.clear();
    if (!E.allFinite() || !e.allFinite()) return STEP1_QP;
    if (lb != nullptr && !(lb->array() <= ub->array()).all()) return STEP1_QP;  // also NaN
    const int dual = dual_active_set(F, f, E, e, lb, ub, set);
    if (dual == DUAL_INFEASIBLE) return STEP1_QP;
    if (dual == DUAL_OPTIMAL) {
      SMat Q, R;
      if (solve_on(nullptr, nullptr, &F, &f, E, e, lb, ub, set, v, Q, R) &&
          (lb == nullptr || met_bounds(v, *lb, *ub))) {
        active = set;
        return STEP1_SOLVED;
      }
    }
    return equality_optimum(nullptr, nullptr, E, e, lb, ub, v, active, &F, &f,
                            dual == DUAL_OPTIMAL ? &set : nullptr);
  }

  /// Whether v meets the bounds to 1e-12 (1 + max|v|) (the dual method's own tolerance);
  /// where it does, v is moved onto any bound it passes by that rounding.
  static bool met_bounds(SVec &v, const SVec &lb, const SVec &ub) {
    const double tol = 1e-12 * (1.0 + v.cwiseAbs().maxCoeff());
    for (Eigen::Index i = 0; i < v.size(); ++i)
      if (lb[i] - v[i] > tol || v[i] - ub[i] > tol) return false;
    v = v.cwiseMax(lb).cwiseMin(ub);
    return true;
  }
};

// -- the joint limits' acceleration bounds (JointLimits.bounds; docs/equations.md) ----------
inline double np_max(double a, double b) { return (a > b || a != a) ? a : b; }
inline double np_min(double a, double b) { return (a < b || a != a) ? a : b; }

inline double upper2(double dist, double qd, double Ts, double a, double Ts2, double a4,
                     double a2, double A) {
  const double b = Ts2 * qd + A * a;
  const double disc = b * b - a4 * (qd * qd - (2 * A) * (dist - Ts * qd));
  const double root = (-b + std::sqrt(np_max(disc, 0.0))) / a2;
  return disc >= 0 ? root : -A;
}

/// The bounds on qdd [rad/s^2] before an empty interval is resolved: lb, ub from the
/// acceleration, velocity and position limits, lb_pos, ub_pos from the position limits alone
/// (the largest qdd that can still stop before the limit).
inline void joint_limit_unresolved(const SVec &q_min, const SVec &q_max, const SVec &qd_max,
                                   const SVec &qdd_max, double Ts, const SVec &q,
                                   const SVec &qd, SVec &lb, SVec &ub, SVec &lb_pos,
                                   SVec &ub_pos) {
  const Eigen::Index n = q.size();
  const double a = Ts * Ts, Ts2 = 2 * Ts, a4 = 4 * a, a2 = 2 * a;
  lb.resize(n);
  ub.resize(n);
  lb_pos.resize(n);
  ub_pos.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double lo = q_min[i], hi = q_max[i], vmax = qd_max[i], A = qdd_max[i];
    const double x = q[i], v = qd[i];
    ub_pos[i] = upper2(hi - x, v, Ts, a, Ts2, a4, a2, A);
    lb_pos[i] = -upper2(x - lo, -v, Ts, a, Ts2, a4, a2, A);
    ub[i] = np_min(np_min(A, (vmax - v) / Ts), ub_pos[i]);
    lb[i] = np_max(np_max(-A, (-vmax - v) / Ts), lb_pos[i]);
  }
}

/// (lb, ub) on qdd [rad/s^2] from the position, velocity and acceleration limits (each (n,))
/// at (q, qd), into lb, ub: an empty interval (lb > ub) becomes the braking value, the
/// position bound of the side it moves toward clipped to [-qdd_max, qdd_max].
inline void joint_limit_bounds(const SVec &q_min, const SVec &q_max, const SVec &qd_max,
                               const SVec &qdd_max, double Ts, const SVec &q, const SVec &qd,
                               SVec &lb, SVec &ub) {
  SVec lb_pos, ub_pos;
  joint_limit_unresolved(q_min, q_max, qd_max, qdd_max, Ts, q, qd, lb, ub, lb_pos, ub_pos);
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    const double A = qdd_max[i];
    if (lb[i] > ub[i]) lb[i] = ub[i] = np_min(np_max(qd[i] > 0 ? ub_pos[i] : lb_pos[i], -A), A);
  }
}

/// (lb2, ub2) on qdd(k+1) [rad/s^2] (JointLimits.acceleration_targets): the unresolved
/// bounds, an empty interval becoming the violated side's bound clipped to [-qdd_max,
/// qdd_max] (ub moving up, lb otherwise).
inline void joint_limit_acceleration_targets(const SVec &q_min, const SVec &q_max,
                                             const SVec &qd_max, const SVec &qdd_max,
                                             double Ts, const SVec &q, const SVec &qd,
                                             SVec &lb2, SVec &ub2) {
  SVec lb_pos, ub_pos;
  joint_limit_unresolved(q_min, q_max, qd_max, qdd_max, Ts, q, qd, lb2, ub2, lb_pos, ub_pos);
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    const double A = qdd_max[i];
    if (lb2[i] > ub2[i]) lb2[i] = ub2[i] = np_min(np_max(qd[i] > 0 ? ub2[i] : lb2[i], -A), A);
  }
}

/// (lb, ub) on the jerk qddd [rad/s^3] at (q, qd, qdd) (JointLimits.jerk_bounds): qdd +
/// Ts v within the acceleration targets and |v| <= qddd_max; where those contradict, the
/// jerk that mends the most, +-qddd_max.
inline void joint_limit_jerk_bounds(const SVec &q_min, const SVec &q_max, const SVec &qd_max,
                                    const SVec &qdd_max, const SVec &qddd_max, double Ts,
                                    const SVec &q, const SVec &qd, const SVec &qdd, SVec &lb,
                                    SVec &ub) {
  SVec lb2, ub2;
  joint_limit_acceleration_targets(q_min, q_max, qd_max, qdd_max, Ts, q, qd, lb2, ub2);
  const Eigen::Index n = q.size();
  lb.resize(n);
  ub.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double Jm = qddd_max[i];
    const double lo = (lb2[i] - qdd[i]) / Ts, hi = (ub2[i] - qdd[i]) / Ts;
    double l = np_max(-Jm, lo), u = np_min(Jm, hi);
    if (l > u) l = u = lo > Jm ? Jm : -Jm;
    lb[i] = l;
    ub[i] = u;
  }
}

}  // namespace opspace_native
