// The active set of a strictly convex least-squares problem under equalities and bounds,
//   min 1/2 ||F v - f||^2  subject to  E v = e,  lb <= v <= ub,
// by Goldfarb and Idnani's dual active-set method ("A numerically stable dual method for
// solving strictly convex quadratic programs", Math. Programming 27, 1983), on the problem
// rewritten in u = R v (F = Q R, a Householder QR of the factor, never F^T F): there the cost
// is 1/2 ||u - u0||^2 (u0 = (Q^T f)_{1:n}), whose Hessian is the identity, so the method
// starts from J = I and keeps J and the active normals' triangular factor by Givens
// rotations. From the unconstrained minimiser it adds the most violated bound (distance in u)
// with a full or partial step, releasing an active bound whose multiplier would turn
// negative: each change lowers no multiplier below zero and raises the cost, so it ends in
// finitely many steps at the optimum, or proves the equalities and bounds contradict.
//
// Only the active set is used (StackCore::weighted_optimum): the answer itself is solved
// again on that set by the null-space method on F's rows, whose accuracy does not pass
// through R^-1 (cond(R) reaches 1e8 with the thesis's 1e10 : Ts^2 weights).
#pragma once

#include <Eigen/Dense>

#include <cmath>
#include <limits>
#include <vector>

namespace opspace_native {

/// The dual method's outcome.
enum DualStatus { DUAL_OPTIMAL = 0, DUAL_INFEASIBLE = 1, DUAL_FAILED = 2 };

/// The active bounds (as +-(joint + 1), + upper, - lower) of the problem above at its
/// optimum, in the order they were added. F (p, n) of full column rank, f (p,); E (k, n),
/// e (k,); lb, ub (n,) or null (then only the equalities). DUAL_FAILED: F rank deficient,
/// dependent equalities, or max_steps changes of the active set without an answer.
inline int dual_active_set(const Eigen::MatrixXd &F, const Eigen::VectorXd &f,
                           const Eigen::MatrixXd &E, const Eigen::VectorXd &e,
                           const Eigen::VectorXd *lb, const Eigen::VectorXd *ub,
                           std::vector<int> &active, int max_steps = 100) {
  using Mat = Eigen::MatrixXd;
  using Vec = Eigen::VectorXd;
  active.clear();
  const Eigen::Index n = F.cols(), k = E.rows();
  if (F.rows() < n || k > n) return DUAL_FAILED;
  Eigen::HouseholderQR<Mat> qr(F);
  const Mat R = qr.matrixQR().topRows(n).triangularView<Eigen::Upper>();
  const Vec dR = R.diagonal().cwiseAbs();
  if (!R.allFinite() || dR.minCoeff() <= 1e-14 * dR.maxCoeff()) return DUAL_FAILED;
  const Vec u0 = (qr.householderQ().transpose() * f).head(n);
  // the constraints' normals in u: a bound on v_i is row i of R^-1, an equality E R^-1
  const Mat Rinv = R.triangularView<Eigen::Upper>().solve(Mat::Identity(n, n));
  const Mat ER = E * Rinv;
  const Vec rinv_norm = Rinv.rowwise().norm();

  Mat J = Mat::Identity(n, n);  // J = [J1 J2]: J1^T N = Ra for the active normals N
  Mat Ra = Mat::Zero(n, n);     // upper triangular in its leading q x q block
  Vec mult = Vec::Zero(n);      // the active constraints' multipliers
  std::vector<int> ids;         // active: equality j as -(n + 1 + j), bounds +-(i + 1)
  Eigen::Index q = 0;
  Vec x = u0, d(n), z(n), r(n), normal(n);

  auto normal_of = [&](int id, Vec &out) {
    if (id <= -(n + 1)) out = ER.row(-id - n - 1).transpose();
    else if (id < 0) out = Rinv.row(-id - 1).transpose();
    else out = -Rinv.row(id - 1).transpose();
  };
  auto slack_of = [&](int id) {  // >= 0 where met (equalities: e_j - E_j v, signed)
    if (id <= -(n + 1)) return e[-id - n - 1] - ER.row(-id - n - 1).dot(x);
    const double vi = Rinv.row(std::abs(id) - 1).dot(x);
    return id < 0 ? vi - (*lb)[-id - 1] : (*ub)[id - 1] - vi;
  };
  // directions for the normal n_p: z = J2 J2^T n_p (primal), r = Ra^-1 J1^T n_p (dual)
  auto directions = [&](const Vec &np) {
    d.noalias() = J.transpose() * np;
    z.noalias() = J.rightCols(n - q) * d.tail(n - q);
    if (q) r.head(q) = Ra.topLeftCorner(q, q).triangularView<Eigen::Upper>().solve(d.head(q));
  };
  auto add = [&](int id) {  // d = J^T n_p: rotate its tail into d[q]
    for (Eigen::Index j = n - 1; j > q; --j) {
      const double h = std::hypot(d[j - 1], d[j]);
      if (h == 0.0) continue;
      const double c = d[j - 1] / h, s = d[j] / h;
      d[j - 1] = h;
      d[j] = 0.0;
      for (Eigen::Index i = 0; i < n; ++i) {
        const double a = J(i, j - 1), b = J(i, j);
        J(i, j - 1) = c * a + s * b;
        J(i, j) = -s * a + c * b;
      }
    }
    if (std::abs(d[q]) <= 1e-13 * d.norm()) return false;  // dependent on the active ones
    Ra.col(q).head(q + 1) = d.head(q + 1);
    ids.push_back(id);
    ++q;
    return true;
  };
  auto drop = [&](Eigen::Index l) {  // remove column l of Ra, back to triangular
    for (Eigen::Index j = l; j + 1 < q; ++j) {
      Ra.col(j) = Ra.col(j + 1);
      mult[j] = mult[j + 1];
    }
    Ra.col(q - 1).setZero();
    for (Eigen::Index j = l; j + 1 < q; ++j) {
      const double h = std::hypot(Ra(j, j), Ra(j + 1, j));
      if (h == 0.0) continue;
      const double c = Ra(j, j) / h, s = Ra(j + 1, j) / h;
      for (Eigen::Index m = j; m + 1 < q; ++m) {
        const double a = Ra(j, m), b = Ra(j + 1, m);
        Ra(j, m) = c * a + s * b;
        Ra(j + 1, m) = -s * a + c * b;
      }
      for (Eigen::Index i = 0; i < n; ++i) {
        const double a = J(i, j), b = J(i, j + 1);
        J(i, j) = c * a + s * b;
        J(i, j + 1) = -s * a + c * b;
      }
    }
    ids.erase(ids.begin() + l);
    --q;
    Ra.row(q).setZero();
  };

  // a normal moves x (z != 0) where its part in the free space, ||J2^T n_p||, exceeds its
  // rounding, ~eps ||n_p||: the light directions' normals are 1e8 times the heavy ones', so
  // a free space of heavy directions leaves a part of 1e-8 ||n_p||, which is a real step
  const double free_floor = 1e-13 * 1e-13;
  // the equalities first, each with a full step (nothing to release: all active are equalities)
  for (Eigen::Index j = 0; j < k; ++j) {
    const int id = -static_cast<int>(n + 1 + j);
    normal_of(id, normal);
    directions(normal);
    const double zn = z.dot(normal);
    if (!(zn > free_floor * normal.squaredNorm())) return DUAL_FAILED;  // dependent rows
    const double t = slack_of(id) / zn;
    x += t * z;
    if (q) mult.head(q) -= t * r.head(q);
    if (!add(id)) return DUAL_FAILED;
    mult[q - 1] = t;
  }
  if (lb == nullptr) return DUAL_OPTIMAL;

  const double inf = std::numeric_limits<double>::infinity();
  for (int step = 0; step < max_steps; ++step) {
    // the most violated bound, by its distance in u
    const Vec v = Rinv * x;
    const double tol = 1e-12 * (1.0 + v.cwiseAbs().maxCoeff());
    int p = 0;
    double worst = 0.0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double below = (*lb)[i] - v[i], above = v[i] - (*ub)[i];
      if (below > tol && below / rinv_norm[i] > worst) {
        worst = below / rinv_norm[i];
        p = -static_cast<int>(i + 1);
      }
      if (above > tol && above / rinv_norm[i] > worst) {
        worst = above / rinv_norm[i];
        p = static_cast<int>(i + 1);
      }
    }
    if (p == 0) {
      for (int id : ids)
        if (id > -(n + 1)) active.push_back(id);
      return DUAL_OPTIMAL;
    }
    normal_of(p, normal);
    double mult_p = 0.0;
    for (;;) {  // full step (p added) or partial steps (an active bound released)
      if (++step > max_steps) return DUAL_FAILED;
      directions(normal);
      double t1 = inf;
      Eigen::Index l = -1;
      for (Eigen::Index j = 0; j < q; ++j) {
        if (ids[j] <= -(n + 1) || r[j] <= 0.0) continue;  // equalities are never released
        const double t = mult[j] / r[j];
        if (t < t1) { t1 = t; l = j; }
      }
      const double zn = z.dot(normal);
      const double t2 = zn > free_floor * normal.squaredNorm() ? -slack_of(p) / zn : inf;
      const double t = std::min(t1, t2);
      if (t == inf) return DUAL_INFEASIBLE;  // no step meets bound p: they contradict
      if (q) mult.head(q) -= t * r.head(q);
      mult_p += t;
      if (t2 < inf) x += t * z;
      if (t == t2) {
        if (!add(p)) return DUAL_FAILED;
        mult[q - 1] = mult_p;
        break;
      }
      drop(l);
    }
  }
  return DUAL_FAILED;
}

}  // namespace opspace_native
