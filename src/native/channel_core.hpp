// The filtered torque channel as the controller models it (docs/equations.md §11), three
// kernels, each written once and called by the Python object it serves:
//  - FilterModel (opspace.control.filter_estimate.FilterEstimate): the controller's model of
//    the channel's delay line and filter on its own commands, its prediction of the filtered
//    torque x3 d steps ahead and now, the push of a command;
//  - Linearization (opspace.control.feedback_linearization.FeedbackLinearization): the
//    belief's acceleration under x3, the analytic rate terms from Pinocchio's RNEA
//    derivatives (RobotModel.dynamics_rate, the friction's rate optionally), and the
//    simplified feedback linearisation (5.14);
//  - ChannelCore (opspace.control.filtered_channel.FilteredTorqueChannel): the two above, the
//    acceleration at the predicted state (the measured backward difference plus the model's
//    change over the delay, or the model's alone), the discrete form of the law, the outer
//    loop's jerk k2 (a - qdd), and the whole step. The channel's state lives in the caller's
//    numpy arrays. The tests check the law against the plant it linearises
//    (tests/test_feedback_linearization.py, tests/test_controllers3.py) and the prediction
//    against the filter's exact steps (tests/test_filter_estimate.py).
#pragma once

#include "plant_core.hpp"

namespace opspace_native {

/// The filter model's ZOH step and output, and the delay line's length d [steps].
struct FilterModel {
  int d = 0;
  Mat Ad;  // (k, k)
  Vec Bd, C;  // (k,)
  double D = 0.0;

  /// The output with state x (n, k) and input u (n,).
  Vec output(const RowMat &x, const Vec &u) const { return x * C + D * u; }

  /// x3 d steps ahead (FilterEstimate.predict): the model's state advanced over the delay
  /// line's inputs, the last known input standing in for this step's.
  Vec predict_x3(const RowMat &x, const RowMat &line, const Vec &u_last) const {
    RowMat xp = x;
    for (int j = 0; j < d; ++j) xp = RowMat(xp * Ad.transpose() + line.row(j).transpose() * Bd.transpose());
    const Vec u_pred = d ? Vec(line.row(d - 1).transpose()) : Vec(u_last);
    return output(xp, u_pred);
  }

  /// The filtered torque now (FilterEstimate.x3_now).
  Vec x3_now(const RowMat &x, const RowMat &line, const Vec &u_last) const {
    return output(x, d ? Vec(line.row(0).transpose()) : Vec(u_last));
  }

  /// FilterEstimate.push: the filter model advances over [k, k + 1) with the input
  /// tau(k - d); tau enters the delay line.
  void push(const Vec &tau, Eigen::Ref<RowMat> x, Eigen::Ref<RowMat> line,
            Eigen::Ref<Vec> u_last) const {
    if (d == 0) {
      x = RowMat(x * Ad.transpose() + tau * Bd.transpose());
      u_last = tau;
    } else {
      x = RowMat(x * Ad.transpose() + line.row(0).transpose() * Bd.transpose());
      for (int j = 0; j + 1 < line.rows(); ++j) line.row(j) = line.row(j + 1);
      line.row(line.rows() - 1) = tau.transpose();
    }
  }
};

/// The simplified feedback linearisation (5.14) on a belief: per joint a filter
/// alpha / (s + beta), the belief's B, N = n_scale (C qd + g) and friction.
struct Linearization {
  Dynamics *dyn = nullptr;  // the belief's twin (RobotModel.twin), shared
  double n_scale = 1.0;
  bool friction = false, friction_rate = false;
  Friction fr;
  Vec inv_alpha_v, beta_v;  // per joint 1/alpha, beta

  Mat B_;  // workspace

  explicit Linearization(Dynamics &dynamics) : dyn(&dynamics) { B_.setZero(dyn->n, dyn->n); }

  /// The belief's acceleration under the filtered torque x3: B^-1 (x3 - tau_f_hat -
  /// n_scale N) [rad/s^2] (n,).
  Vec acceleration(const Vec &q, const Vec &qd, const Vec &x3) {
    if (!friction) return dyn->forward_dynamics(q, qd, x3, n_scale);
    return dyn->forward_dynamics(q, qd, Vec(x3 - fr.torque(q, qd)), n_scale);
  }

  /// d/dt [B qdd + n_scale N] at constant qdd (Dynamics::dynamics_rate), plus the
  /// friction's rate with friction_rate [N m/s] (n,).
  Vec rate_terms(const Vec &q, const Vec &qd, const Vec &qdd) {
    Vec rate = dyn->dynamics_rate(q, qd, qdd, n_scale);
    if (friction && friction_rate) rate += fr.rate(qd, qdd);
    return rate;
  }

  /// (1/alpha) [B v + rate + beta x3] [N m] (n,): the law (5.14) with the rate terms given.
  Vec torque_for_rate(const Vec &q, const Vec &v, const Vec &rate, const Vec &x3) {
    dyn->mass_matrix_into(q, B_);
    return inv_alpha_v.cwiseProduct(B_ * v + rate + beta_v.cwiseProduct(x3));
  }

  /// The law (5.14) with the analytic rate terms: qddd = v in the belief.
  Vec torque(const Vec &q, const Vec &qd, const Vec &qdd, const Vec &x3, const Vec &v) {
    return torque_for_rate(q, v, rate_terms(q, qd, qdd), x3);
  }
};

struct ChannelCore {
  Linearization fl;
  FilterModel fm;
  double alpha = 0.0, beta = 0.0, Ts = 0.0, one_minus_a = 0.0, b = 0.0;
  bool discrete = true, difference = true;
  double k2 = 0.0;

  ChannelCore(const Linearization &fl_, const FilterModel &fm_) : fl(fl_), fm(fm_) {}

  /// The held command whose mean rate of x3 over the period is the continuous law's
  /// (FilteredTorqueChannel.torque_for_jerk): tau unchanged without discrete.
  Vec held(const Vec &tau, const Vec &x3) const {
    if (!discrete) return tau;
    const Vec r = alpha * tau - beta * x3;
    return (Ts * r + one_minus_a * x3) / b;
  }

  /// The command that makes qddd = v (FilteredTorqueChannel.torque_for_jerk), the rate
  /// terms analytic.
  Vec torque_for_jerk(const Vec &q, const Vec &qd, const Vec &qdd, const Vec &x3,
                      const Vec &v) {
    return held(fl.torque(q, qd, qdd, x3, v), x3);
  }

  /// The same with the rate terms given (the numerical method's).
  Vec torque_for_rate(const Vec &q, const Vec &v, const Vec &rate, const Vec &x3) {
    return held(fl.torque_for_rate(q, v, rate, x3), x3);
  }

  /// The outer loop's jerk with the "acceleration" reference: qdd follows a with the lag
  /// k2 / (s + k2) (FilteredTorqueChannel.jerk_for_acceleration).
  Vec outer_jerk(const Vec &a, const Vec &qdd) const { return k2 * (a - qdd); }

  /// The measured acceleration (FilteredTorqueChannel.measured_acceleration): the backward
  /// difference of the measured velocity, zero at the first step; remembers meas_qd.
  Vec measured_acceleration(const Vec &meas_qd, double dt, bool first,
                            Eigen::Ref<Vec> qd_prev) const {
    const Vec qdd_now = backward_difference(meas_qd, dt, first, qd_prev);
    qd_prev = meas_qd;
    return qdd_now;
  }

  /// The backward difference alone (qd_prev unchanged).
  static Vec backward_difference(const Vec &meas_qd, double dt, bool first,
                                 const Eigen::Ref<const Vec> &qd_prev) {
    return first ? Vec(Vec::Zero(meas_qd.size())) : Vec((meas_qd - qd_prev) / dt);
  }

  /// (qdd, x3) at the state (q, qd) the command acts on (FilteredTorqueChannel.state):
  /// x3 from the filter model, qdd the model's under it, or with `difference` the measured
  /// acceleration now plus the model's change from the measured state now to (q, qd).
  /// ext: a known J^T h (n,) or empty.
  void state(const Vec &q, const Vec &qd, const Vec &meas_q, const Vec &meas_qd, double dt,
             const Vec &ext, bool first, const RowMat &x, const RowMat &line,
             const Vec &u_last, Eigen::Ref<Vec> qd_prev, Eigen::Ref<Vec> qdd_out,
             Eigen::Ref<Vec> x3_out) {
    const bool has_ext = ext.size() > 0;
    const Vec x3 = fm.predict_x3(x, line, u_last);
    Vec qdd = fl.acceleration(q, qd, has_ext ? Vec(x3 + ext) : x3);
    if (difference) {
      const Vec qdd_now = measured_acceleration(meas_qd, dt, first, qd_prev);
      if (fm.d) {
        const Vec x3n = fm.x3_now(x, line, u_last);
        qdd = qdd_now + qdd - fl.acceleration(meas_q, meas_qd, has_ext ? Vec(x3n + ext) : x3n);
      } else {
        qdd = qdd_now;
      }
    }
    qdd_out = qdd;
    x3_out = x3;
  }

  /// One step: into tau_out the command, qdd_out, x3_out the acceleration and filtered
  /// torque it was computed with; advances the state arrays x (n, k), line (max(d, 1), n),
  /// u_last (n,), qd_prev (n,) as FilterEstimate.push and measured_acceleration do.
  void step(const Vec &q, const Vec &qd, const Vec &meas_q, const Vec &meas_qd, double dt,
            const Vec &ext, const Vec &a, bool first, Eigen::Ref<RowMat> x,
            Eigen::Ref<RowMat> line, Eigen::Ref<Vec> u_last, Eigen::Ref<Vec> qd_prev,
            Eigen::Ref<Vec> tau_out, Eigen::Ref<Vec> qdd_out, Eigen::Ref<Vec> x3_out) {
    state(q, qd, meas_q, meas_qd, dt, ext, first, x, line, u_last, qd_prev, qdd_out, x3_out);
    const Vec qdd = qdd_out, x3 = x3_out;
    // the outer loop's jerk, then the linearisation (5.14) and its discrete form
    const Vec v = outer_jerk(a, qdd);
    const Vec tau = torque_for_jerk(q, qd, qdd, x3, v);
    fm.push(tau, x, line, u_last);
    tau_out = tau;
  }
};

}  // namespace opspace_native
