// The simulation loop's period, compiled (opspace.sim.simulate._loop on its fused path,
// opspace.sim.fused): for each period, the ideal sensor's reading (the true q, qd and, with a
// wrench sensor, the zero wrench), Controller.step's measured interval, a controller's
// compiled step (run_loop takes it as a function: the op-space SMPC's, smpc_core.hpp, with
// OpSpaceSMPC._step_compiled's bookkeeping of the state, or the joint-space SMC's kernel,
// joint_smc_core.hpp), the log row, the torque channel's delay line (DelayLine.push) and the plant's quiet period
// (PlantCore.advance, plant_core.hpp), in the order the Python loop runs them. It stops and
// hands the loop back where a part would: before a period whose plant is not quiet (an end
// stop within reach) or whose controller step needs the Python step (nothing of that period
// done), and after a period with a non-finite torque or state (the Python loop's own stops).
// The state lives in the caller's numpy arrays; the per-period Python loop is the reference
// (tests/test_fused.py compares the two bit for bit).
#pragma once

#include "joint_smc_core.hpp"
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

/// The plant's side of a run of periods and the run's common logs (the caller's arrays).
struct LoopPlant {
  PlantCore &plant;
  Dynamics &truth;
  const RowMat3 &truth_Rref;
  Eigen::Ref<Vec> q, qd;
  Eigen::Ref<RowMat> x, dbuf;
  int delay_d;
  Eigen::Ref<BoolVec> saturated;
  Eigen::Ref<Vec> tau_m;
  double hsub;
  int substeps;
};
struct LoopLogs {
  Eigen::Ref<Vec> t;
  Eigen::Ref<RowMat> q, qd, tau, pose, wrench, tau_m;
  Eigen::Ref<Vec> ctrl_time;
};

/// Periods k0 .. k1 - 1 of the loop (see the file's comment) for any controller: ``step(t,
/// meas_q, meas_qd, dt, tau)`` is its step on the exact reading with the measured interval,
/// false where it needs the Python step (nothing of the period done), its bookkeeping
/// included (timed as the controller's); ``log(k)`` writes its signals' row k. ``delay_i``:
/// the delay line's index, advanced. Returns (periods done, why it stopped, ROS34PW2 steps
/// redone, the plant's step count after, the controller's last stamp and interval).
template <class StepFn, class LogFn>
std::tuple<long, int, long, long, double, double> run_loop(
    StepFn &&step, LogFn &&log, LoopPlant &pl, LoopLogs &L, int n, long k0, long k1,
    long plant_k, double Ts, double ctrl_Ts, double dt_snap, double t_last, double dt_last,
    int &delay_i) {
  auto rows_ok = [&](const Eigen::Ref<RowMat> &a, int cols) {
    return a.rows() >= k1 && a.cols() == cols;
  };
  if (k0 < 0 || k1 < k0 || L.t.size() < k1 || L.ctrl_time.size() < k1 || !rows_ok(L.q, n) ||
      !rows_ok(L.qd, n) || !rows_ok(L.tau, n) || !rows_ok(L.pose, 6) || !rows_ok(L.wrench, 6) ||
      !rows_ok(L.tau_m, n))
    throw std::invalid_argument("run_periods: every log needs k1 rows of its width");
  if (pl.q.size() != n || pl.qd.size() != n || pl.tau_m.size() != n ||
      pl.saturated.size() != n || pl.plant.dyn.n != n || pl.truth.n != n || pl.delay_d < 0 ||
      (pl.delay_d > 0 && (pl.dbuf.rows() < pl.delay_d || pl.dbuf.cols() != n ||
                          delay_i < 0 || delay_i >= pl.delay_d)))
    throw std::invalid_argument("run_periods: a state array has the wrong size");
  using clock = std::chrono::steady_clock;
  const Vec no_direct(0);
  Vec tau(n), u(n), meas_q(n), meas_qd(n);
  Eigen::Matrix<double, 6, 1> pose;
  long kinks = 0;
  auto out = [&](long k, int why) {
    return std::make_tuple(k - k0, why, kinks, plant_k, t_last, dt_last);
  };
  for (long k = k0; k < k1; ++k) {
    const double t = static_cast<double>(plant_k) * Ts;  // Plant.t = k Ts
    if (pl.plant.stops.near_any(pl.q, pl.qd, Ts)) return out(k, LOOP_PLANT);
    meas_q = pl.q;  // Sensor.read, exact
    meas_qd = pl.qd;
    const auto c0 = clock::now();
    double dt = t - t_last;  // Controller.step
    if (std::abs(dt - ctrl_Ts) <= dt_snap * ctrl_Ts) dt = ctrl_Ts;
    if (!step(t, meas_q, meas_qd, dt, tau)) return out(k, LOOP_CONTROLLER);
    t_last = t;
    dt_last = dt;
    L.ctrl_time[k] = std::chrono::duration<double>(clock::now() - c0).count();
    // the log row (simulate._loop)
    L.t[k] = t;
    L.q.row(k) = pl.q.transpose();
    L.qd.row(k) = pl.qd.transpose();
    L.tau.row(k) = tau.transpose();
    pl.truth.pose(pl.q, pl.truth_Rref, pose);
    L.pose.row(k) = pose.transpose();
    L.wrench.row(k).setZero();
    log(k);
    if (!tau.allFinite()) return out(k + 1, LOOP_TORQUE);
    // the delay line, then the plant's period
    if (pl.delay_d == 0) {
      u = tau;
    } else {
      u = pl.dbuf.row(delay_i).transpose();
      pl.dbuf.row(delay_i) = tau.transpose();
      delay_i = (delay_i + 1) % pl.delay_d;
    }
    kinks += pl.plant.advance(pl.q, pl.qd, u, no_direct, pl.x, pl.q, pl.qd, pl.x, pl.tau_m,
                              pl.saturated, pl.hsub, pl.substeps);
    ++plant_k;
    L.tau_m.row(k) = pl.tau_m.transpose();
    if (!(pl.q.allFinite() && pl.qd.allFinite())) return out(k + 1, LOOP_STATE);
  }
  return out(k1, LOOP_DONE);
}

/// Periods k0 .. k1 - 1 of the loop with the op-space SMPC's compiled step (at order 2 or
/// 3) and OpSpaceSMPC._step_compiled's bookkeeping of its state. ``code_out``/``na_out``: per
/// period, the step's answer code (1: step 1, 2/3: step 2) and its number of active bounds,
/// for the task stack's bookkeeping.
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
    Eigen::Ref<IVec> na_out,
    // the 3rd-order law (SMPCCore.step3: the state's qd_eq / qd_prev are its qdd_eq /
    // qdd_prev) and its log of the predicted acceleration (qdd_pred; unread at order 2)
    bool order3, Eigen::Ref<RowMat> log_qdd) {
  const int n = ctrl.n, m = ctrl.m;
  auto rows_ok = [&](const Eigen::Ref<RowMat> &a, int cols) {
    return a.rows() >= k1 && a.cols() == cols;
  };
  if (code_out.size() < k1 || na_out.size() < k1 || !rows_ok(log_sigma, n) ||
      !rows_ok(log_S, m) || !rows_ok(log_v_eq, n) || !rows_ok(log_v_smc, n) ||
      !rows_ok(log_x, m) || !rows_ok(log_fallback, 1))
    throw std::invalid_argument("run_periods: every log needs k1 rows of its width");
  if (order3 && (!rows_ok(log_qdd, n) || ctrl.channel == nullptr))
    throw std::invalid_argument("run_periods: the 3rd-order law needs its channel and qdd log");
  if (v_eq_prev.size() != n || a_prev.size() != n || flags.size() != F_COUNT)
    throw std::invalid_argument("run_periods: a state array has the wrong size");
  const Vec h6 = Vec::Zero(6);
  const bool sta = ctrl.switching == SW_STA || ctrl.switching == SW_SMOOTH_STA;
  Vec sigma(n), S(m), v_eq(n), v_smc(n), xp(m), qdd(n);
  int code = 0, na = 0;
  auto step = [&](double, const Vec &meas_q, const Vec &meas_qd, double dt, Vec &tau) {
    if (order3)
      std::tie(code, na) = ctrl.step3(
          meas_q, meas_qd, dt, has_h, h6, x_d, theta0, q_lock, flags[F_FIRST] != 0, Ix, Ih, c,
          qd_eq, qd_prev, Vec(v_eq_prev), dx_prev, h_prev, pbuf, flags[F_PRED_I], sw_w,
          sw_fprev, flags[F_HAS_FPREV] != 0, ch_x, ch_line, ch_u_last, ch_qd_prev,
          flags[F_CH_FIRST] != 0, sigma, S, v_eq, v_smc, xp, tau, E, active, qdd);
    else
      std::tie(code, na) = ctrl.step(
          meas_q, meas_qd, dt, has_h, h6, x_d, M, D, K, theta0, q_lock, flags[F_FIRST] != 0,
          Ix, Ih, c, qd_eq, qd_prev, Vec(v_eq_prev), dx_prev, h_prev, pbuf, flags[F_PRED_I],
          sw_w, sw_fprev, flags[F_HAS_FPREV] != 0, ch_x, ch_line, ch_u_last, ch_qd_prev,
          flags[F_CH_FIRST] != 0, sigma, S, v_eq, v_smc, xp, tau, E, active);
    if (!code) return false;
    // OpSpaceSMPC._step_compiled's bookkeeping (the order-2 law's acceleration a_prev; the
    // 3rd-order law hands the jerk over)
    if (sta) flags[F_HAS_FPREV] = 1;
    if (ctrl.channel != nullptr) {
      if (!order3) a_prev = v_eq + v_smc;
      flags[F_CH_FIRST] = 0;
    }
    if (ctrl.d) flags[F_PRED_I] = (flags[F_PRED_I] + 1) % ctrl.d;
    flags[F_FIRST] = 0;
    v_eq_prev = v_eq;
    return true;
  };
  auto log = [&](long k) {
    code_out[k] = code;
    na_out[k] = na;
    log_sigma.row(k) = sigma.transpose();
    log_S.row(k) = S.transpose();
    log_v_eq.row(k) = v_eq.transpose();
    log_v_smc.row(k) = v_smc.transpose();
    log_x.row(k) = xp.transpose();
    log_fallback(k, 0) = 0.0;
    if (order3) log_qdd.row(k) = qdd.transpose();
  };
  LoopPlant pl{plant, truth, truth_Rref, q, qd, x, dbuf, delay_d, saturated, tau_m, hsub,
               substeps};
  LoopLogs L{log_t, log_q, log_qd, log_tau, log_pose, log_wrench, log_tau_m, log_ctrl_time};
  return run_loop(step, log, pl, L, n, k0, k1, plant_k, Ts, ctrl.Ts, dt_snap, t_last, dt_last,
                  flags[F_DELAY_I]);
}

/// Periods k0 .. k1 - 1 of the loop with the joint-space SMC's kernel (its compiled
/// switching law, the torque by inverse dynamics; JointSMC._step's signals logged). Returns run_loop's tuple and the delay
/// line's index after.
inline std::tuple<long, int, long, long, double, double, int> run_joint_smc_periods(
    const JointSMCKernel &kernel, JointSMCState &s, PlantCore &plant, Dynamics &truth,
    const RowMat3 &truth_Rref, long k0, long k1, long plant_k, double Ts, double dt_snap,
    double t_last, double dt_last,
    // the plant's state, in place
    Eigen::Ref<Vec> q, Eigen::Ref<Vec> qd, Eigen::Ref<RowMat> x, Eigen::Ref<RowMat> dbuf,
    int delay_d, int delay_i, Eigen::Ref<BoolVec> saturated, Eigen::Ref<Vec> tau_m,
    double hsub, int substeps,
    // the run's logs, row k written by period k
    Eigen::Ref<Vec> log_t, Eigen::Ref<RowMat> log_q, Eigen::Ref<RowMat> log_qd,
    Eigen::Ref<RowMat> log_tau, Eigen::Ref<RowMat> log_pose, Eigen::Ref<RowMat> log_wrench,
    Eigen::Ref<RowMat> log_tau_m, Eigen::Ref<Vec> log_ctrl_time, Eigen::Ref<RowMat> log_sigma,
    Eigen::Ref<RowMat> log_v_eq, Eigen::Ref<RowMat> log_v_smc, Eigen::Ref<RowMat> log_q_pred,
    Eigen::Ref<RowMat> log_q_d,
    // per period: whether a joint limit cut v_eq, and v_eq before the cut (the task stack's
    // bookkeeping of its clips)
    Eigen::Ref<IVec> clipped_out, Eigen::Ref<RowMat> log_v_eq_free) {
  const int n = kernel.p.n;
  if (!kernel.p.inverse_dynamics)
    throw std::invalid_argument("run_joint_smc_periods: the torque by inverse dynamics only");
  for (const Eigen::Ref<RowMat> *a :
       {&log_sigma, &log_v_eq, &log_v_smc, &log_q_pred, &log_q_d, &log_v_eq_free})
    if (a->rows() < k1 || a->cols() != n)
      throw std::invalid_argument("run_joint_smc_periods: every log needs k1 rows of width n");
  if (clipped_out.size() < k1)
    throw std::invalid_argument("run_joint_smc_periods: clipped_out needs k1 entries");
  auto step = [&](double t, const Vec &meas_q, const Vec &meas_qd, double dt, Vec &tau) {
    kernel.step(s, t, meas_q, meas_qd, dt);
    tau = s.tau;
    return true;
  };
  auto log = [&](long k) {
    log_sigma.row(k) = s.sigma.transpose();
    log_v_eq.row(k) = s.v_eq.transpose();
    log_v_smc.row(k) = s.v_smc.transpose();
    log_q_pred.row(k) = s.q_pred.transpose();
    log_q_d.row(k) = s.q_d.transpose();
    clipped_out[k] = s.clipped ? 1 : 0;
    if (s.clipped) log_v_eq_free.row(k) = s.v_eq_free.transpose();
  };
  LoopPlant pl{plant, truth, truth_Rref, q, qd, x, dbuf, delay_d, saturated, tau_m, hsub,
               substeps};
  LoopLogs L{log_t, log_q, log_qd, log_tau, log_pose, log_wrench, log_tau_m, log_ctrl_time};
  const auto r = run_loop(step, log, pl, L, n, k0, k1, plant_k, Ts, kernel.p.Ts, dt_snap,
                          t_last, dt_last, delay_i);
  return std::tuple_cat(r, std::make_tuple(delay_i));
}

/// Periods k0 .. k1 - 1 of the loop with the joint-space SMC's kernel at order 3 (JointSMC3:
/// its compiled switching law, the torque by the channel's kernels, the channel's state
/// arrays advanced in place; JointSMC3._step's signals logged). ch_first (1,): the channel's
/// "nothing pushed yet", in and out. Returns run_loop's tuple and the delay line's index
/// after.
inline std::tuple<long, int, long, long, double, double, int> run_joint_smc3_periods(
    const JointSMCKernel &kernel, JointSMCState &s, ChannelCore &ch, Eigen::Ref<RowMat> ch_x,
    Eigen::Ref<RowMat> ch_line, Eigen::Ref<Vec> ch_u_last, Eigen::Ref<Vec> ch_qd_prev,
    Eigen::Ref<IVec> ch_first, PlantCore &plant, Dynamics &truth, const RowMat3 &truth_Rref,
    long k0, long k1, long plant_k, double Ts, double dt_snap, double t_last, double dt_last,
    // the plant's state, in place
    Eigen::Ref<Vec> q, Eigen::Ref<Vec> qd, Eigen::Ref<RowMat> x, Eigen::Ref<RowMat> dbuf,
    int delay_d, int delay_i, Eigen::Ref<BoolVec> saturated, Eigen::Ref<Vec> tau_m,
    double hsub, int substeps,
    // the run's logs, row k written by period k
    Eigen::Ref<Vec> log_t, Eigen::Ref<RowMat> log_q, Eigen::Ref<RowMat> log_qd,
    Eigen::Ref<RowMat> log_tau, Eigen::Ref<RowMat> log_pose, Eigen::Ref<RowMat> log_wrench,
    Eigen::Ref<RowMat> log_tau_m, Eigen::Ref<Vec> log_ctrl_time, Eigen::Ref<RowMat> log_sigma,
    Eigen::Ref<RowMat> log_v_eq, Eigen::Ref<RowMat> log_v_smc, Eigen::Ref<RowMat> log_q_pred,
    Eigen::Ref<RowMat> log_q_d, Eigen::Ref<RowMat> log_qdd_pred,
    // per period: whether a joint limit cut v_eq, and v_eq before the cut
    Eigen::Ref<IVec> clipped_out, Eigen::Ref<RowMat> log_v_eq_free) {
  const int n = kernel.p.n;
  if (kernel.p.order != 3 || !kernel.p.channel_torque)
    throw std::invalid_argument(
        "run_joint_smc3_periods: the order-3 kernel with the torque by the channel's law");
  for (const Eigen::Ref<RowMat> *a : {&log_sigma, &log_v_eq, &log_v_smc, &log_q_pred, &log_q_d,
                                      &log_qdd_pred, &log_v_eq_free})
    if (a->rows() < k1 || a->cols() != n)
      throw std::invalid_argument("run_joint_smc3_periods: every log needs k1 rows of width n");
  if (clipped_out.size() < k1 || ch_first.size() != 1)
    throw std::invalid_argument("run_joint_smc3_periods: clipped_out (k1,), ch_first (1,)");
  if (ch.fl.dyn->n != n || ch_x.rows() != n || ch_x.cols() != ch.fm.Ad.rows() ||
      ch_line.cols() != n || ch_line.rows() < std::max(ch.fm.d, 1) || ch_u_last.size() != n ||
      ch_qd_prev.size() != n)
    throw std::invalid_argument("run_joint_smc3_periods: a channel of the kernel's n joints "
                                "and its arrays x (n, order), line (max(d, 1), n), u_last, "
                                "qd_prev (n,)");
  auto step = [&](double t, const Vec &meas_q, const Vec &meas_qd, double dt, Vec &tau) {
    kernel.step3(s, ch, {ch_x, ch_line, ch_u_last, ch_qd_prev, ch_first[0] != 0}, t, meas_q,
                 meas_qd, dt);
    ch_first[0] = 0;
    tau = s.tau;
    return true;
  };
  auto log = [&](long k) {
    log_sigma.row(k) = s.sigma.transpose();
    log_v_eq.row(k) = s.v_eq.transpose();
    log_v_smc.row(k) = s.v_smc.transpose();
    log_q_pred.row(k) = s.q_pred.transpose();
    log_q_d.row(k) = s.q_d.transpose();
    log_qdd_pred.row(k) = s.qdd_pred.transpose();
    clipped_out[k] = s.clipped ? 1 : 0;
    if (s.clipped) log_v_eq_free.row(k) = s.v_eq_free.transpose();
  };
  LoopPlant pl{plant, truth, truth_Rref, q, qd, x, dbuf, delay_d, saturated, tau_m, hsub,
               substeps};
  LoopLogs L{log_t, log_q, log_qd, log_tau, log_pose, log_wrench, log_tau_m, log_ctrl_time};
  const auto r = run_loop(step, log, pl, L, n, k0, k1, plant_k, Ts, kernel.p.Ts, dt_snap,
                          t_last, dt_last, delay_i);
  return std::tuple_cat(r, std::make_tuple(delay_i));
}

}  // namespace opspace_native
