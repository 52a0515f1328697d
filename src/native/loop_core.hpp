// The simulation loop's period, compiled (opspace.sim.simulate._loop on its fused path,
// opspace.sim.fused): for each period, the ideal sensor's reading (the true q, qd and, with a
// wrench sensor, the zero wrench), Controller.step's measured interval, the op-space SMPC's
// compiled step (smpc_core.hpp) with OpSpaceSMPC._step_compiled's bookkeeping of the state,
// the log row, the torque channel's delay line (DelayLine.push) and the plant's quiet period
// (PlantCore.advance, plant_core.hpp), in the order the Python loop runs them. It stops and
// hands the loop back where a part would: before a period whose plant is not quiet (an end
// stop within reach) or whose controller step needs the Python step (nothing of that period
// done), and after a period with a non-finite torque or state (the Python loop's own stops).
// The state lives in the caller's numpy arrays; the per-period Python loop is the reference
// (tests/test_fused.py compares the two bit for bit).
#pragma once

#include "smpc_core.hpp"

#include <chrono>
#include <stdexcept>
#include <tuple>

namespace opspace_native {

/// Why run_periods returned.
enum LoopStop {
  LOOP_DONE = 0,        // every period asked for
  LOOP_CONTROLLER = 1,  // the controller's step needs the Python step (period not begun)
  LOOP_PLANT = 2,       // the plant is not on its quiet path (period not begun)
  LOOP_TORQUE = 3,      // the period's torque is not finite (logged; the plant not advanced)
  LOOP_STATE = 4,       // the plant's state is not finite after the period (logged)
};

/// The integer state run_periods reads and advances (an int32 array of this length).
enum LoopFlag {
  F_PRED_I = 0,  // ChainPredictor._i
  F_HAS_FPREV,   // SuperTwisting._f_prev is set
  F_CH_FIRST,    // FilteredTorqueChannel._first
  F_FIRST,       // OpSpaceSMPC._first
  F_DELAY_I,     // DelayLine._i
  F_COUNT
};

/// Periods k0 .. k1 - 1 of the loop (see the file's comment). Returns (periods done, why it
/// stopped, ROS34PW2 steps redone, the plant's step count after, the controller's last
/// stamp, its last measured interval). ``code_out``/``na_out``: per period, the step's
/// answer code (1: step 1, 2/3: step 2) and its number of active bounds, for the task
/// stack's bookkeeping.
inline std::tuple<long, int, long, long, double, double> run_periods(
    SMPCCore &ctrl, PlantCore &plant, Dynamics &truth, const RowMat3 &truth_Rref,
    long k0, long k1, long plant_k, double Ts, double dt_snap, double t_last, double dt_last,
    bool has_h, const Vec &x_d, const Vec &M, const Vec &D, const Vec &K, const Vec &theta0,
    const Vec &q_lock,
    // the controller's state, in place
    Eigen::Ref<Vec> Ix, Eigen::Ref<Vec> Ih, Eigen::Ref<Vec> c, Eigen::Ref<Vec> qd_eq,
    Eigen::Ref<Vec> qd_prev, Eigen::Ref<Vec> v_eq_prev, Eigen::Ref<Vec> dx_prev,
    Eigen::Ref<Vec> h_prev, Eigen::Ref<RowMat> pbuf, Eigen::Ref<Vec> sw_w,
    Eigen::Ref<Vec> sw_fprev, Eigen::Ref<RowMat> ch_x, Eigen::Ref<RowMat> ch_line,
    Eigen::Ref<Vec> ch_u_last, Eigen::Ref<Vec> ch_qd_prev, Eigen::Ref<RowMat3> E,
    Eigen::Ref<IVec> active, Eigen::Ref<Vec> a_prev, Eigen::Ref<IVec> flags,
    // the plant's state, in place
    Eigen::Ref<Vec> q, Eigen::Ref<Vec> qd, Eigen::Ref<RowMat> x, Eigen::Ref<RowMat> dbuf,
    int delay_d, Eigen::Ref<BoolVec> saturated, Eigen::Ref<Vec> tau_m, double hsub,
    int substeps,
    // the run's logs, row k written by period k
    Eigen::Ref<Vec> log_t, Eigen::Ref<RowMat> log_q, Eigen::Ref<RowMat> log_qd,
    Eigen::Ref<RowMat> log_tau, Eigen::Ref<RowMat> log_pose, Eigen::Ref<RowMat> log_wrench,
    Eigen::Ref<RowMat> log_tau_m, Eigen::Ref<Vec> log_ctrl_time, Eigen::Ref<RowMat> log_sigma,
    Eigen::Ref<RowMat> log_S, Eigen::Ref<RowMat> log_v_eq, Eigen::Ref<RowMat> log_v_smc,
    Eigen::Ref<RowMat> log_x, Eigen::Ref<RowMat> log_fallback, Eigen::Ref<IVec> code_out,
    Eigen::Ref<IVec> na_out) {
  const int n = ctrl.n, m = ctrl.m;
  auto rows_ok = [&](const Eigen::Ref<RowMat> &a, int cols) {
    return a.rows() >= k1 && a.cols() == cols;
  };
  if (k0 < 0 || k1 < k0 || log_t.size() < k1 || log_ctrl_time.size() < k1 ||
      code_out.size() < k1 || na_out.size() < k1 || !rows_ok(log_q, n) ||
      !rows_ok(log_qd, n) || !rows_ok(log_tau, n) || !rows_ok(log_pose, 6) ||
      !rows_ok(log_wrench, 6) || !rows_ok(log_tau_m, n) || !rows_ok(log_sigma, n) ||
      !rows_ok(log_S, m) || !rows_ok(log_v_eq, n) || !rows_ok(log_v_smc, n) ||
      !rows_ok(log_x, m) || !rows_ok(log_fallback, 1))
    throw std::invalid_argument("run_periods: every log needs k1 rows of its width");
  if (q.size() != n || qd.size() != n || tau_m.size() != n || saturated.size() != n ||
      v_eq_prev.size() != n || a_prev.size() != n || flags.size() != F_COUNT ||
      plant.dyn.n != n || truth.n != n || delay_d < 0 ||
      (delay_d > 0 && (dbuf.rows() < delay_d || dbuf.cols() != n)))
    throw std::invalid_argument("run_periods: a state array has the wrong size");
  using clock = std::chrono::steady_clock;
  const Vec h6 = Vec::Zero(6), no_direct(0);
  const bool sta = ctrl.switching == SW_STA || ctrl.switching == SW_SMOOTH_STA;
  Vec sigma(n), S(m), v_eq(n), v_smc(n), xp(m), tau(n), u(n), meas_q(n), meas_qd(n);
  Eigen::Matrix<double, 6, 1> pose;
  long kinks = 0;
  auto out = [&](long k, int why) {
    return std::make_tuple(k - k0, why, kinks, plant_k, t_last, dt_last);
  };
  for (long k = k0; k < k1; ++k) {
    const double t = static_cast<double>(plant_k) * Ts;  // Plant.t = k Ts
    if (plant.stops.near_any(q, qd, Ts)) return out(k, LOOP_PLANT);
    meas_q = q;  // Sensor.read, exact
    meas_qd = qd;
    const auto c0 = clock::now();
    double dt = t - t_last;  // Controller.step
    if (std::abs(dt - ctrl.Ts) <= dt_snap * ctrl.Ts) dt = ctrl.Ts;
    const auto [code, na] = ctrl.step(
        meas_q, meas_qd, dt, has_h, h6, x_d, M, D, K, theta0, q_lock, flags[F_FIRST] != 0,
        Ix, Ih, c, qd_eq, qd_prev, Vec(v_eq_prev), dx_prev, h_prev, pbuf, flags[F_PRED_I],
        sw_w, sw_fprev, flags[F_HAS_FPREV] != 0, ch_x, ch_line, ch_u_last, ch_qd_prev,
        flags[F_CH_FIRST] != 0, sigma, S, v_eq, v_smc, xp, tau, E, active);
    if (!code) return out(k, LOOP_CONTROLLER);
    // OpSpaceSMPC._step_compiled's bookkeeping
    t_last = t;
    dt_last = dt;
    if (sta) flags[F_HAS_FPREV] = 1;
    if (ctrl.channel != nullptr) {
      a_prev = v_eq + v_smc;
      flags[F_CH_FIRST] = 0;
    }
    if (ctrl.d) flags[F_PRED_I] = (flags[F_PRED_I] + 1) % ctrl.d;
    flags[F_FIRST] = 0;
    v_eq_prev = v_eq;
    log_ctrl_time[k] = std::chrono::duration<double>(clock::now() - c0).count();
    code_out[k] = code;
    na_out[k] = na;
    // the log row (simulate._loop)
    log_t[k] = t;
    log_q.row(k) = q.transpose();
    log_qd.row(k) = qd.transpose();
    log_tau.row(k) = tau.transpose();
    truth.pose(q, truth_Rref, pose);
    log_pose.row(k) = pose.transpose();
    log_wrench.row(k).setZero();
    log_sigma.row(k) = sigma.transpose();
    log_S.row(k) = S.transpose();
    log_v_eq.row(k) = v_eq.transpose();
    log_v_smc.row(k) = v_smc.transpose();
    log_x.row(k) = xp.transpose();
    log_fallback(k, 0) = 0.0;
    if (!tau.allFinite()) return out(k + 1, LOOP_TORQUE);
    // the delay line, then the plant's period
    if (delay_d == 0) {
      u = tau;
    } else {
      int &i = flags[F_DELAY_I];
      u = dbuf.row(i).transpose();
      dbuf.row(i) = tau.transpose();
      i = (i + 1) % delay_d;
    }
    kinks += plant.advance(q, qd, u, no_direct, x, q, qd, x, tau_m, saturated, hsub, substeps);
    ++plant_k;
    log_tau_m.row(k) = tau_m.transpose();
    if (!(q.allFinite() && qd.allFinite())) return out(k + 1, LOOP_STATE);
  }
  return out(k1, LOOP_DONE);
}

}  // namespace opspace_native
