// One step of the filtered torque channel, compiled (opspace.control.filtered_channel.
// FilteredTorqueChannel.step with its default law): the filter model's prediction of x3
// (FilterEstimate.predict, x3_now), the acceleration at the predicted state (the measured
// backward difference plus the model's change over the delay, or the model's alone), the
// outer loop's jerk k2 (a - qdd), the simplified feedback linearisation (5.14) with the
// analytic rate terms from Pinocchio's RNEA derivatives (RobotModel.dynamics_rate, the
// friction's rate optionally), its discrete form, and the push of the command into the
// filter model. The channel's state lives in the caller's numpy arrays (the Python path and
// this one take turns on the same state). FilteredTorqueChannel.step with native = False is
// the reference (tests/test_native_channel.py).
#pragma once

#include "plant_core.hpp"

namespace opspace_native {

struct ChannelCore {
  Dynamics *dyn = nullptr;  // the belief's twin (RobotModel._native_twin), shared
  double n_scale = 1.0;
  bool friction = false, friction_rate = false;
  Friction fr;
  Vec inv_alpha_v, beta_v;  // the linearisation's per-joint 1/alpha, beta
  double alpha = 0.0, beta = 0.0, Ts = 0.0, one_minus_a = 0.0, b = 0.0;
  bool discrete = true, difference = true;
  double k2 = 0.0;
  int d = 0;  // the delay estimate [steps]
  Mat Ad;     // the filter model's ZOH step (k, k), Bd (k,), output C (k,), D
  Vec Bd, C;
  double D = 0.0;

  // workspaces
  Mat B_, dq_, dv_, da_;
  Vec zero_;

  ChannelCore(Dynamics &dynamics) : dyn(&dynamics) {
    const int n = dyn->n;
    B_.setZero(n, n);
    dq_.setZero(n, n);
    dv_.setZero(n, n);
    da_.setZero(n, n);
    zero_.setZero(n);
  }

  /// RobotModel.forward_dynamics of the belief with its friction taken from the torque:
  /// B^-1 (tau - tau_f_hat - n_scale N) (FeedbackLinearization.acceleration).
  Vec acceleration(const Vec &q, const Vec &qd, const Vec &x3) {
    Vec tau = x3;
    if (friction) tau -= fr.torque(q, qd);
    if (n_scale != 1.0)
      tau += (1.0 - n_scale) * dyn->nonlinear_effects(q, qd);
    return dyn->aba(q, qd, tau);
  }

  /// d/dt [B qdd + n_scale N] at constant qdd (RobotModel.dynamics_rate), plus the
  /// friction's rate with friction_rate.
  Vec rate_terms(const Vec &q, const Vec &qd, const Vec &qdd) {
    dq_.setZero();
    dv_.setZero();
    da_.setZero();
    dyn->rnea_derivatives(q, qd, qdd, dq_, dv_, da_);
    Vec rate = dq_ * qd + dv_ * qdd;
    if (n_scale != 1.0) {
      dq_.setZero();
      dv_.setZero();
      da_.setZero();
      dyn->rnea_derivatives(q, qd, zero_, dq_, dv_, da_);
      rate -= (1.0 - n_scale) * (dq_ * qd + dv_ * qdd);
    }
    if (friction && friction_rate)
      rate += fr.rate(qd, qdd);
    return rate;
  }

  /// The filter model's output with state x (n, k) and input u (n,).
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

  /// The measured acceleration (FilteredTorqueChannel.measured_acceleration): the backward
  /// difference of the measured velocity, zero at the first step; remembers meas_qd.
  Vec measured_acceleration(const Vec &meas_qd, double dt, bool first,
                            Eigen::Ref<Vec> qd_prev) const {
    const Vec qdd_now = first ? Vec(Vec::Zero(meas_qd.size())) : Vec((meas_qd - qd_prev) / dt);
    qd_prev = meas_qd;
    return qdd_now;
  }

  /// The command that makes qddd = v (FilteredTorqueChannel.torque_for_jerk): the
  /// simplified feedback linearisation (5.14) and its discrete form.
  Vec torque_for_jerk(const Vec &q, const Vec &qd, const Vec &qdd, const Vec &x3,
                      const Vec &v) {
    dyn->mass_matrix_into(q, B_);
    Vec tau = inv_alpha_v.cwiseProduct(B_ * v + rate_terms(q, qd, qdd) + beta_v.cwiseProduct(x3));
    if (discrete) {
      const Vec r = alpha * tau - beta * x3;
      tau = (Ts * r + one_minus_a * x3) / b;
    }
    return tau;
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

  /// One step: into tau_out the command, qdd_out, x3_out the acceleration and filtered
  /// torque it was computed with; advances the state arrays x (n, k), line (max(d, 1), n),
  /// u_last (n,), qd_prev (n,) as FilterEstimate.push and measured_acceleration do.
  void step(const Vec &q, const Vec &qd, const Vec &meas_q, const Vec &meas_qd, double dt,
            const Vec &ext, const Vec &a, bool first, Eigen::Ref<RowMat> x,
            Eigen::Ref<RowMat> line, Eigen::Ref<Vec> u_last, Eigen::Ref<Vec> qd_prev,
            Eigen::Ref<Vec> tau_out, Eigen::Ref<Vec> qdd_out, Eigen::Ref<Vec> x3_out) {
    const bool has_ext = ext.size() > 0;
    const Vec x3 = predict_x3(x, line, u_last);
    Vec qdd = acceleration(q, qd, has_ext ? Vec(x3 + ext) : x3);
    if (difference) {
      const Vec qdd_now = measured_acceleration(meas_qd, dt, first, qd_prev);
      if (d) {
        const Vec x3n = x3_now(x, line, u_last);
        qdd = qdd_now + qdd - acceleration(meas_q, meas_qd, has_ext ? Vec(x3n + ext) : x3n);
      } else {
        qdd = qdd_now;
      }
    }
    // the outer loop's jerk, then the linearisation (5.14) and its discrete form
    const Vec v = k2 * (a - qdd);
    const Vec tau = torque_for_jerk(q, qd, qdd, x3, v);
    push(tau, x, line, u_last);
    tau_out = tau;
    qdd_out = qdd;
    x3_out = x3;
  }
};

}  // namespace opspace_native
