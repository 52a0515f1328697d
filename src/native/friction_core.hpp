// Joint friction, thesis eq. (4.20), continuous through zero velocity (docs/equations.md
// §3.3): for |qd| >= qd_th
//
//     tau_f = [tc + (ts - tc) exp(-a |qd|)] sgn(qd) + kv qd + eta (q + q0)
//
// and for |qd| < qd_th the straight line through the values at -qd_th and +qd_th. This is the
// only place the formula is written: opspace.core.friction.FrictionModel (the plant's truth,
// the controllers' compensation) calls this kernel, and the compiled plant, channel and
// controllers hold a copy of the same struct. tests/friction_reference.py is its readable
// reference.
#pragma once

#include "dynamics.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace opspace_native {

/// np.sign of a float: -1, 0 (of its sign) or 1; NaN stays NaN.
inline double np_sign(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : v); }

/// The friction of n joints: the parameters (each (n,)) and what the band and the
/// derivative need of them, computed once.
struct Friction {
  Vec qd_th, band_slope, tc, dts, kv, eta, q0, neg_a, dslope;  // dslope = -(ts - tc) a

  Friction() = default;

  /// tc, ts [N m], a [s/rad], kv [N m s/rad], eta [N m/rad], q0 [rad], qd_th [rad/s] > 0.
  Friction(const Vec &tc_, const Vec &ts, const Vec &a, const Vec &kv_, const Vec &eta_,
           const Vec &q0_, const Vec &qd_th_)
      : qd_th(same_size(qd_th_, tc_)), tc(tc_), dts(same_size(ts, tc_) - tc_),
        kv(same_size(kv_, tc_)), eta(same_size(eta_, tc_)), q0(same_size(q0_, tc_)),
        neg_a(-same_size(a, tc_)) {
    const Eigen::Index n = tc_.size();
    // the velocity-dependent part's value at +qd_th over qd_th: the band's slope
    band_slope.resize(n);
    dslope.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const double tau_th = (tc[i] + dts[i] * std::exp(neg_a[i] * qd_th[i])) + kv[i] * qd_th[i];
      band_slope[i] = tau_th / qd_th[i];
      dslope[i] = -dts[i] * a[i];
    }
  }

  Eigen::Index n() const { return tc.size(); }

  /// v, if it has as many values as tc (one per joint); else invalid_argument.
  static const Vec &same_size(const Vec &v, const Vec &tc) {
    if (v.size() != tc.size())
      throw std::invalid_argument("friction: every parameter needs " +
                                  std::to_string(tc.size()) + " values (one per joint), got " +
                                  std::to_string(v.size()));
    return v;
  }

  /// The friction torque [N m] (n,) at one state, opposing motion.
  Vec torque(const Vec &q, const Vec &qd) const {
    Vec out(qd.size());
    torque_into(q, qd, out);
    return out;
  }

  void torque_into(const Vec &q, const Vec &qd, Vec &out) const {
    const Eigen::Index n = qd.size();
    for (Eigen::Index i = 0; i < n; ++i) out[i] = joint_torque(i, q[i], qd[i]);
  }

  /// Joint i's torque at position x, velocity v.
  double joint_torque(Eigen::Index i, double x, double v) const {
    double t;
    if (std::abs(v) < qd_th[i]) {
      t = band_slope[i] * v;
    } else {
      const double e = std::exp(neg_a[i] * std::abs(v));
      t = (tc[i] + dts[i] * e) * np_sign(v) + kv[i] * v;
    }
    return t + eta[i] * (x + q0[i]);
  }

  /// Joint i's d tau_f / d qd at velocity v [N m s/rad].
  double joint_slope(Eigen::Index i, double v) const {
    return std::abs(v) < qd_th[i] ? band_slope[i]
                                  : dslope[i] * std::exp(neg_a[i] * std::abs(v)) + kv[i];
  }

  /// Diagonal of d tau_f / d qd [N m s/rad] (n,).
  Vec dtorque_dqd(const Vec &qd) const {
    const Eigen::Index n = qd.size();
    Vec out(n);
    for (Eigen::Index i = 0; i < n; ++i) out[i] = joint_slope(i, qd[i]);
    return out;
  }

  /// d tau_f / dt along the motion q' = qd, qd' = qdd [N m/s] (n,).
  Vec rate(const Vec &qd, const Vec &qdd) const {
    return eta.cwiseProduct(qd) + dtorque_dqd(qd).cwiseProduct(qdd);
  }

  /// torque of each row of Q, QD (m, n) into a (m, n) result.
  RowMat torque_rows(const Eigen::Ref<const RowMat> &Q, const Eigen::Ref<const RowMat> &QD) const {
    RowMat out(QD.rows(), QD.cols());
    for (Eigen::Index r = 0; r < QD.rows(); ++r)
      for (Eigen::Index i = 0; i < QD.cols(); ++i) out(r, i) = joint_torque(i, Q(r, i), QD(r, i));
    return out;
  }

  /// dtorque_dqd of each row of QD (m, n).
  RowMat dtorque_rows(const Eigen::Ref<const RowMat> &QD) const {
    RowMat out(QD.rows(), QD.cols());
    for (Eigen::Index r = 0; r < QD.rows(); ++r)
      for (Eigen::Index i = 0; i < QD.cols(); ++i) out(r, i) = joint_slope(i, QD(r, i));
    return out;
  }
};

}  // namespace opspace_native
