// The op-space SMPC's whole control step, compiled (opspace.control.opspace_smpc.
// OpSpaceSMPC._step, order 2, constant gains and target): the integrals over the measured
// interval, the d-step prediction of the chain, the kinematics pass at the predicted state,
// the QP's rows (impedance; the lower level's joint-velocity and posture tasks; locked
// joints, orientation hold) and the joint
// limits' bounds, step 1 of the task stack in closed form (stack_core.hpp), the sliding
// variable with its null-space surface, the switching function, and the torque (the belief's
// inverse dynamics with its friction compensation, or the filtered channel's step,
// channel_core.hpp). Where step 1 is proved infeasible, step 2 (the weighted problem) in
// closed form too. All or nothing: where a step needs the QP (or J J^T is singular) it
// returns 0 having changed nothing, and the Python step runs instead. The state lives in
// the caller's numpy arrays. OpSpaceSMPC._step with native_step = False (and every compiled
// part off) is the reference (tests/test_native_step.py).
#pragma once

#include "channel_core.hpp"
#include "stack_core.hpp"
#include "switching_core.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace opspace_native {

/// numpy's floored modulo of floats (np.mod) and opspace's wrap to (-pi, pi].
inline double np_mod(double a, double b) {
  double r = std::fmod(a, b);
  if (r != 0.0) {
    if ((b < 0) != (r < 0)) r += b;
  } else {
    r = std::copysign(0.0, b);
  }
  return r;
}
inline double wrap_angle(double a) { return M_PI - np_mod(M_PI - a, 2 * M_PI); }

using IVec = Eigen::Matrix<int, Eigen::Dynamic, 1>;

enum NullSpace { NS_VELOCITY = 0, NS_ONE_STEP, NS_SIMPLIFIED, NS_NONE };

struct SMPCCore {
  Dynamics *dyn = nullptr;       // the belief's twin (shared, kept alive)
  ChannelCore *channel = nullptr;  // the filtered channel's step, or none
  int n = 0, m = 0, d = 0;
  double Ts = 0.0;
  IVec idx;                 // task coordinates, indices into (x, y, z, roll, pitch, yaw)
  bool position_only = true;
  Eigen::Matrix3d Rref = Eigen::Matrix3d::Identity();
  double Q1 = 1e10;         // the impedance task's weight (the top level; step 2)
  /// A task of the lower level, in the stack's order: the joint-velocity task (rows Ts I,
  /// -qd) or a posture task (rows I, -kd qd - kp (q - q_p)), with its weight.
  struct LowerTask {
    bool posture = false;
    Vec q_p;
    double kp = 0.0, kd = 0.0, w = 1.0;
  };
  std::vector<LowerTask> lower;
  Mat pA;                   // the predictor's chain (2, 2) and input column (2,)
  Vec pBv;
  IVec locked, hold;        // locked joints (priority 0), held Euler angles (priority 1)
  double l1 = 3.0, l2 = 2.0;
  bool has_limits = false;
  Vec q_min, q_max, qd_max, qdd_max;
  double lim_Ts = 0.0;
  StackCore stack;
  int null_space = NS_VELOCITY;
  bool ismc = true, use_wrench = true;
  int switching = SW_NONE;
  Vec sw_K, sw_delta, sw_k1, sw_k2;  // (n,) each (the first-order gains, the STA's)
  double sta_delta = 0.1, sta_Ts = 0.0;  // the super-twisting's smoothing and its period [s]
  bool friction_comp = false;  // the belief's friction at the predicted velocity (no channel)
  Friction fc;
  double n_scale = 1.0;
  // order 3 (OpSpaceSMPC3, step3): the 3rd-order impedance, the constraints' third pole, the
  // jerk limits and the central difference's step scale of the task jerk
  Vec P3, Q3, R3, T3;
  double l3 = 1.1;
  Vec qddd_max;
  double jerk_step_scale = 1e-5;  // jerk_kinematics.STEP_SCALE

  explicit SMPCCore(Dynamics &dynamics) : dyn(&dynamics) { n = dyn->n; }

  void add_velocity_task(double w) { lower.push_back({false, Vec(), 0.0, 0.0, w}); }
  void add_posture_task(const Vec &q_p, double kp, double kd, double w) {
    lower.push_back({true, q_p, kp, kd, w});
  }

  void set_channel(ChannelCore &ch) { channel = &ch; }
  void clear_channel() { channel = nullptr; }

  /// The selected task coordinates (m,) of a pose (x, y, z, roll, pitch, yaw) (6,).
  Vec select(const Eigen::Matrix<double, 6, 1> &pose) const {
    Vec x(m);
    for (int j = 0; j < m; ++j) x[j] = pose[idx[j]];
    return x;
  }

  /// OpSpaceSMPC._x_of: the task coordinates at q (m,) (RobotModel.position or .pose).
  Vec x_of(const Vec &q) {
    Eigen::Matrix<double, 6, 1> pose = Eigen::Matrix<double, 6, 1>::Zero();
    if (position_only) {
      Eigen::Vector3d p;
      RowMat3 R;
      dyn->placement(q, p, R);
      pose.head<3>() = p;
    } else {
      dyn->pose(q, RowMat3(Rref), pose);
    }
    return select(pose);
  }

  /// OpSpaceSMPC._dx: x - x_d with the angle rows wrapped.
  Vec dx_of(const Vec &x, const Vec &x_d) const {
    Vec dx = x - x_d;
    if (!position_only)
      for (int j = 0; j < m; ++j)
        if (idx[j] >= 3) dx[j] = wrap_angle(dx[j]);
    return dx;
  }

  /// The equivalent control from the QP's rows (TaskStack.solve on its closed forms): step 1
  /// (the top level Eq[:m] and the constraints Eq[m:] as equalities, the lower level's
  /// normalised cost, the bounds lb, ub if any), and step 2 (the weighted problem) where step 1
  /// is proved infeasible. Returns 1 (step 1), 2 (step 2, the top level gave way), 3 (step
  /// 2, it held), 0 where the Python step must (the QP).
  int solve(const Mat &Eq, const Vec &e, const Mat &A_low, const Vec &b_low, const Vec &w_low,
            const Vec &lb, const Vec &ub, SVec &v_eq, std::vector<int> &active) {
    const int k0 = static_cast<int>(Eq.rows()), nlow = static_cast<int>(A_low.rows());
    SMat H;
    SVec g;
    StackCore::lower_cost(A_low, b_low, w_low, H, g);
    stack.n = n;
    int status = stack.equality_optimum(&H, &g, Eq, e, has_limits ? &lb : nullptr,
                                        has_limits ? &ub : nullptr, v_eq, active);
    if (status == STEP1_SOLVED) return 1;
    if (status != STEP1_INFEASIBLE) return 0;
    // step 2 (TaskStack._step_two): Q1 ||A_imp v - b_imp||^2 + sum_t w_t ||A_t v - b_t||^2
    // over the lower tasks, on its factor, the constraints hard, the bounds
    const int kc = k0 - m;
    SMat F(m + nlow, n);
    SVec f(m + nlow);
    const double s1 = std::sqrt(Q1);
    F.topRows(m) = s1 * Eq.topRows(m);
    f.head(m) = s1 * e.head(m);
    const Vec s_low = w_low.cwiseSqrt();
    F.bottomRows(nlow) = s_low.asDiagonal() * A_low;
    f.tail(nlow) = s_low.cwiseProduct(b_low);
    const SMat Ec = Eq.bottomRows(kc);
    const SVec ec = e.tail(kc);
    if (!F.allFinite() || !f.allFinite()) return 0;
    status = stack.weighted_optimum(F, f, Ec, ec, has_limits ? &lb : nullptr,
                                    has_limits ? &ub : nullptr, v_eq, active);
    if (status != STEP1_SOLVED) return 0;
    // TaskStack._gave_way on the top level: a residual above 1e-6 of the rows' scale
    const double r = (Eq.topRows(m) * v_eq - e.head(m)).cwiseAbs().maxCoeff();
    const double scale = 1.0 + e.head(m).cwiseAbs().maxCoeff() +
                         Eq.topRows(m).cwiseAbs().maxCoeff() * v_eq.cwiseAbs().maxCoeff();
    return r > 1e-6 * scale ? 2 : 3;
  }

  /// The sliding variable (OpSpaceSMPC._sigma) from S, the joint rate w of the null-space
  /// surface and its equivalent-control integral w_eq (qd, qd_eq at order 2; qdd, qdd_eq at
  /// order 3); false where J J^T is singular (the Python step's least squares).
  bool sigma_of(const Mat &J, const Vec &S, const Vec &w, const Vec &w_prev,
                const Vec &v_eq_prev_now, const Vec &w_eq, double dt, int answered,
                Vec &sigma) const {
    Vec sigma0 = null_space == NS_ONE_STEP ? Vec(w - (w_prev + dt * v_eq_prev_now))
                                           : Vec(w - w_eq);
    if (null_space == NS_SIMPLIFIED || answered == 2) {
      // the simplified surface, and while the impedance gives way (OpSpaceSMPC._sigma:
      // J^T S would drive the SMC through the constraints toward an impedance that
      // cannot hold)
      sigma = sigma0;
      return true;
    }
    sigma = J.transpose() * S;
    if (null_space != NS_NONE) {
      const Mat JJt = J * J.transpose();
      Eigen::PartialPivLU<Mat> lu(JJt);
      const Mat &LU = lu.matrixLU();
      for (int i = 0; i < LU.rows(); ++i)
        if (LU(i, i) == 0.0) return false;  // singular: the Python step's least squares
      const Vec y = lu.solve(J * sigma0);
      sigma += sigma0 - J.transpose() * y;
    }
    return true;
  }

  /// S with its integral-SMC offset and the sliding variable: at the first step the offset
  /// that makes S zero (with ismc) and w_eq, the previous w at w, the previous v_eq zero; c
  /// the offset. False where sigma_of is (J J^T singular).
  bool sliding(Vec &S, const Vec &w, const Mat &J, double dt, bool first, int answered,
               const Vec &c_in, const Vec &w_prev_in, const Vec &v_eq_prev, Vec &w_eq, Vec &c,
               Vec &sigma) const {
    Vec w_prev = w_prev_in, v_eq_prev_now = v_eq_prev;
    c = c_in;
    if (first) {
      w_eq = w;
      w_prev = w;
      v_eq_prev_now.setZero();
      if (ismc) c = -S;
    }
    S += c;
    return sigma_of(J, S, w, w_prev, v_eq_prev_now, w_eq, dt, answered, sigma);
  }

  /// The selected task coordinates' Jacobian rows (m, n): J's linear rows, J_A's Euler rows.
  Mat task_jacobian(const RowMat &J6, const RowMat &JA) const {
    Mat J(m, n);
    for (int j = 0; j < m; ++j) {
      const int i = idx[j];
      J.row(j) = i < 3 ? Eigen::RowVectorXd(J6.row(i)) : Eigen::RowVectorXd(JA.row(i - 3));
    }
    return J;
  }

  /// The measured wrench h6 (force, moment; world frame) in the task coordinates (m,): the
  /// moment through the Euler-rate map (E^T R_ref^T); zero without a wrench or use_wrench.
  Vec task_wrench(bool has_h, const Vec &h6, const RowMat3 &E) const {
    Vec h = Vec::Zero(m);
    if (use_wrench && has_h) {
      Vec hf(6);
      hf.head<3>() = h6.head<3>();
      hf.tail<3>() = Eigen::Matrix3d(E).transpose() * Rref.transpose() * h6.tail<3>();
      for (int j = 0; j < m; ++j) h[j] = hf[idx[j]];
    }
    return h;
  }

  /// The integrals at the predicted time: the measured part Ix, Ih plus the predicted
  /// intermediate states' errors (traj[0]'s from the measured x_meas) and d Ts h.
  void predicted_integrals(const Vec &Ix, const Vec &Ih, const Vec &h,
                           const std::vector<Mat> &traj, const Vec &x_meas, const Vec &x_d,
                           Vec &Ixp, Vec &Ihp) {
    Ixp = Ix;
    Ihp = Ih + (d * Ts) * h;
    for (int j = 0; j < d; ++j)
      Ixp += Ts * dx_of(j ? x_of(Vec(traj[j].row(0).transpose())) : x_meas, x_d);
  }

  /// The chain's states k .. k + d (ChainPredictor.predict, trajectory) from z at k, (L, n)
  /// each, L the predictor's chain length.
  std::vector<Mat> predict(const Mat &z0, const Eigen::Ref<RowMat> &pbuf, int p_i) const {
    std::vector<Mat> traj{z0};
    Mat z = z0;
    for (int j = 0; j < d; ++j) {
      z = pA * z + pBv * pbuf.row((p_i + j) % d);
      traj.push_back(z);
    }
    return traj;
  }

  /// One step. Returns (code, number of active bounds) when it answered (the state arrays
  /// advanced, the outputs written): code 1 by step 1, 2 by step 2 with the impedance given
  /// way, 3 by step 2 with it held; (0, 0) when the Python step must (nothing changed).
  std::pair<int, int> step(
      const Vec &meas_q, const Vec &meas_qd, double dt, bool has_h, const Vec &h6,
      const Vec &x_d, const Vec &M, const Vec &D, const Vec &K, const Vec &theta0,
      const Vec &q_lock, bool first,
      // the controller's state: in place
      Eigen::Ref<Vec> Ix_io, Eigen::Ref<Vec> Ih_io, Eigen::Ref<Vec> c_io,
      Eigen::Ref<Vec> qd_eq_io, Eigen::Ref<Vec> qd_prev_io, const Vec &v_eq_prev,
      Eigen::Ref<Vec> dx_prev_io, Eigen::Ref<Vec> h_prev_io, Eigen::Ref<RowMat> pbuf,
      int p_i, Eigen::Ref<Vec> sw_w, Eigen::Ref<Vec> sw_fprev, bool has_fprev,
      // the channel's state (ignored without a channel)
      Eigen::Ref<RowMat> ch_x, Eigen::Ref<RowMat> ch_line, Eigen::Ref<Vec> ch_u_last,
      Eigen::Ref<Vec> ch_qd_prev, bool ch_first,
      // outputs
      Eigen::Ref<Vec> sigma_out, Eigen::Ref<Vec> S_out, Eigen::Ref<Vec> v_eq_out,
      Eigen::Ref<Vec> v_smc_out, Eigen::Ref<Vec> x_out, Eigen::Ref<Vec> tau_out,
      Eigen::Ref<RowMat3> E_out, Eigen::Ref<IVec> active_out) {
    // -- the pure part: nothing of the state changes until step 1 has answered
    const Vec x_meas = x_of(meas_q);
    Vec Ix = Ix_io, Ih = Ih_io, qd_eq = qd_eq_io;
    if (!first) {
      Ix += dt * Vec(dx_prev_io);
      Ih += dt * Vec(h_prev_io);
      qd_eq = qd_eq + dt * v_eq_prev;
    }
    // the chain's states k .. k + d (ChainPredictor.predict, trajectory)
    Mat z(2, n);
    z.row(0) = meas_q.transpose();
    z.row(1) = meas_qd.transpose();
    const std::vector<Mat> traj = predict(z, pbuf, p_i);
    const Vec q = traj.back().row(0).transpose(), qd = traj.back().row(1).transpose();
    // the kinematics pass at the predicted state
    Eigen::Vector3d p, theta, JdA_qd;
    RowMat3 R, E;
    RowMat J6(6, n), JA(3, n);
    Eigen::Matrix<double, 6, 1> Jd6;
    dyn->task_kinematics(q, qd, RowMat3(Rref), p, R, theta, J6, Jd6, JA, JdA_qd, E);
    Eigen::Matrix<double, 6, 1> pose;
    pose << p, theta;
    const Vec x = select(pose);
    Vec Jd_qd(m);
    for (int j = 0; j < m; ++j) {
      const int i = idx[j];
      Jd_qd[j] = i < 3 ? Jd6[i] : JdA_qd[i - 3];
    }
    const Mat J = task_jacobian(J6, JA);
    const Vec xd = J * qd;
    const Vec h = task_wrench(has_h, h6, E);
    Vec Ixp, Ihp;
    predicted_integrals(Ix, Ih, h, traj, x_meas, x_d, Ixp, Ihp);
    const Vec dx = dx_of(x, x_d);
    // the QP's rows: impedance (the top level), then the constraints by priority
    const int nl = static_cast<int>(locked.size()), nh = static_cast<int>(hold.size());
    const int k0 = m + nl + nh;
    if (k0 > n) return {0, 0};
    Mat Eq(k0, n);
    Vec e(k0);
    Eq.topRows(m) = M.asDiagonal() * J;
    e.head(m) = h - M.cwiseProduct(Jd_qd) - D.cwiseProduct(xd) - K.cwiseProduct(dx);
    for (int j = 0; j < nl; ++j) {
      const int i = locked[j];
      Eq.row(m + j).setZero();
      Eq(m + j, i) = 1.0;
      e[m + j] = -(l1 + l2) * qd[i] - l1 * l2 * (q[i] - q_lock[i]);
    }
    for (int j = 0; j < nh; ++j) {
      const int a = hold[j];
      Eq.row(m + nl + j) = JA.row(a);
      e[m + nl + j] = -JdA_qd[a] - (l1 + l2) * JA.row(a).dot(qd) -
                      l1 * l2 * wrap_angle(theta[a] - theta0[a]);
    }
    // the lower level: its tasks' rows at the predicted state, stacked in the stack's order
    const int nlow = static_cast<int>(lower.size()) * n;
    if (nlow == 0) return {0, 0};
    Mat A_low(nlow, n);
    Vec b_low(nlow), w_low(nlow);
    for (std::size_t t = 0; t < lower.size(); ++t) {
      const LowerTask &L = lower[t];
      const Eigen::Index r = static_cast<Eigen::Index>(t) * n;
      if (L.posture) {
        A_low.middleRows(r, n).setIdentity();
        b_low.segment(r, n) = -L.kd * qd - L.kp * (q - L.q_p);
      } else {
        A_low.middleRows(r, n) = Ts * Mat::Identity(n, n);
        b_low.segment(r, n) = -qd;
      }
      w_low.segment(r, n).setConstant(L.w);
    }
    Vec lb, ub;
    if (has_limits) joint_limit_bounds(q_min, q_max, qd_max, qdd_max, lim_Ts, q, qd, lb, ub);
    SVec v_eq;
    std::vector<int> active;
    const int answered = solve(Eq, e, A_low, b_low, w_low, lb, ub, v_eq, active);
    if (!answered) return {0, 0};
    // the sliding variable
    Vec S = M.cwiseProduct(xd) + D.cwiseProduct(dx) + K.cwiseProduct(Ixp) - Ihp;
    const Vec &w = qd;
    Vec c, sigma;
    if (!sliding(S, w, J, dt, first, answered, c_io, qd_prev_io, v_eq_prev, qd_eq, c, sigma))
      return {0, 0};
    // -- committed: the switching function, the torque, the state
    Vec v_smc(n);
    switching_law(switching, sw_K, sw_delta, sw_k1, sw_k2, sta_delta, sta_Ts, sigma, dt, sw_w,
                  sw_fprev, has_fprev, v_smc);
    const Vec v = v_eq + v_smc;
    Vec ext;
    if (use_wrench && has_h) ext = J6.transpose() * h6;
    Vec tau(n);
    if (channel == nullptr) {
      tau = dyn->inverse_dynamics(q, qd, v, n_scale);
      if (friction_comp) tau += fc.torque(q, qd);
      if (ext.size()) tau -= ext;
    } else {
      Vec qdd_tmp(n), x3_tmp(n);
      channel->step(q, qd, meas_q, meas_qd, dt, ext, v, ch_first, ch_x, ch_line, ch_u_last,
                    ch_qd_prev, tau, qdd_tmp, x3_tmp);
    }
    if (d) pbuf.row(p_i) = v.transpose();
    Ix_io = Ix;
    Ih_io = Ih;
    c_io = c;
    qd_eq_io = qd_eq;
    qd_prev_io = w;
    dx_prev_io = dx_of(x_meas, x_d);
    h_prev_io = h;
    sigma_out = sigma;
    S_out = S;
    v_eq_out = v_eq;
    v_smc_out = v_smc;
    x_out = x;
    tau_out = tau;
    E_out = E;
    for (std::size_t j = 0; j < active.size(); ++j) active_out[j] = active[j];
    return {answered, static_cast<int>(active.size())};
  }

  /// The end-effector pose's acceleration (x, y, z, roll, pitch, yaw) at (q, qd, qdd):
  /// J qdd + Jd qd with the Euler rows J_A, Jd_A qd (jerk_kinematics._acc).
  Eigen::Matrix<double, 6, 1> pose_acceleration(const Vec &q, const Vec &qd, const Vec &qdd) {
    Eigen::Vector3d p, theta, JdA_qd;
    RowMat3 R, E;
    RowMat J6(6, n), JA(3, n);
    Eigen::Matrix<double, 6, 1> Jd6, acc;
    dyn->task_kinematics(q, qd, RowMat3(Rref), p, R, theta, J6, Jd6, JA, JdA_qd, E);
    acc.head<3>() = J6.topRows(3) * qdd + Jd6.head<3>();
    acc.tail<3>() = JA * qdd + JdA_qd;
    return acc;
  }

  /// One step of the 3rd-order law (OpSpaceSMPC3._step; docs/equations.md §12.3), the
  /// torques through the filtered channel (required): as step, with the chain (q, qd, qdd)
  /// predicted (qdd now the measured difference or the model's under x3 now), the task
  /// jerk's bias by the central difference of jerk_kinematics.task_jerk, the order-3 rows
  /// (ImpedanceTask3 P, Q, R, T; the joint-velocity task Ts^2/2 I, -(qd + Ts qdd); locked
  /// joints and the orientation hold with the poles l1, l2, l3; the jerk bounds), S = P x'' +
  /// Q x' + R (x - x_d) + T int(x - x_d) - int(h), the null-space surface on qdd - qdd_eq,
  /// and tau = the channel's torque for the jerk v. qdd_out: the predicted qdd.
  std::pair<int, int> step3(
      const Vec &meas_q, const Vec &meas_qd, double dt, bool has_h, const Vec &h6,
      const Vec &x_d, const Vec &theta0, const Vec &q_lock, bool first,
      Eigen::Ref<Vec> Ix_io, Eigen::Ref<Vec> Ih_io, Eigen::Ref<Vec> c_io,
      Eigen::Ref<Vec> qdd_eq_io, Eigen::Ref<Vec> qdd_prev_io, const Vec &v_eq_prev,
      Eigen::Ref<Vec> dx_prev_io, Eigen::Ref<Vec> h_prev_io, Eigen::Ref<RowMat> pbuf,
      int p_i, Eigen::Ref<Vec> sw_w, Eigen::Ref<Vec> sw_fprev, bool has_fprev,
      Eigen::Ref<RowMat> ch_x, Eigen::Ref<RowMat> ch_line, Eigen::Ref<Vec> ch_u_last,
      Eigen::Ref<Vec> ch_qd_prev, bool ch_first,
      Eigen::Ref<Vec> sigma_out, Eigen::Ref<Vec> S_out, Eigen::Ref<Vec> v_eq_out,
      Eigen::Ref<Vec> v_smc_out, Eigen::Ref<Vec> x_out, Eigen::Ref<Vec> tau_out,
      Eigen::Ref<RowMat3> E_out, Eigen::Ref<IVec> active_out, Eigen::Ref<Vec> qdd_out) {
    if (channel == nullptr) return {0, 0};
    ChannelCore &ch = *channel;
    // -- the pure part: nothing of the state changes until the QP has answered
    const Vec x_meas = x_of(meas_q);
    Vec Ix = Ix_io, Ih = Ih_io, qdd_eq = qdd_eq_io;
    if (!first) {
      Ix += dt * Vec(dx_prev_io);
      Ih += dt * Vec(h_prev_io);
      qdd_eq = qdd_eq + dt * v_eq_prev;
    }
    // the acceleration now, then the chain's states k .. k + d
    Vec qdd_now;
    if (ch.difference) {
      qdd_now = ChannelCore::backward_difference(meas_qd, dt, ch_first, ch_qd_prev);
    } else {
      qdd_now = ch.fl.acceleration(meas_q, meas_qd, ch.fm.x3_now(ch_x, ch_line, ch_u_last));
    }
    const Vec x3 = ch.fm.predict_x3(ch_x, ch_line, ch_u_last);
    Mat z(3, n);
    z.row(0) = meas_q.transpose();
    z.row(1) = meas_qd.transpose();
    z.row(2) = qdd_now.transpose();
    const std::vector<Mat> traj = predict(z, pbuf, p_i);
    const Vec q = traj.back().row(0).transpose(), qd = traj.back().row(1).transpose(),
              qdd = traj.back().row(2).transpose();
    // the kinematics pass at the predicted state, the task jerk's bias
    Eigen::Vector3d p, theta, JdA_qd;
    RowMat3 R, E;
    RowMat J6(6, n), JA(3, n);
    Eigen::Matrix<double, 6, 1> Jd6;
    dyn->task_kinematics(q, qd, RowMat3(Rref), p, R, theta, J6, Jd6, JA, JdA_qd, E);
    Eigen::Matrix<double, 6, 1> pose, acc6;
    pose << p, theta;
    acc6.head<3>() = J6.topRows(3) * qdd + Jd6.head<3>();
    acc6.tail<3>() = JA * qdd + JdA_qd;
    double wr = 1.0;
    for (int i = 0; i < n; ++i)
      wr = std::max(wr, std::max(std::abs(qd[i]), std::sqrt(std::abs(qdd[i]))));
    const double hs = jerk_step_scale / wr;
    const Eigen::Matrix<double, 6, 1> ap =
        pose_acceleration(q + (hs * qd + 0.5 * hs * hs * qdd), qd + hs * qdd, qdd);
    const Eigen::Matrix<double, 6, 1> am =
        pose_acceleration(q + (-hs * qd + 0.5 * hs * hs * qdd), qd - hs * qdd, qdd);
    const Eigen::Matrix<double, 6, 1> bias6 = (ap - am) / (2.0 * hs);
    const Vec x = select(pose), xdd = select(acc6), bias = select(bias6);
    const Mat J = task_jacobian(J6, JA);
    const Vec xd = J * qd;
    const Vec h = task_wrench(has_h, h6, E);
    Vec Ixp, Ihp;
    predicted_integrals(Ix, Ih, h, traj, x_meas, x_d, Ixp, Ihp);
    const Vec dx = dx_of(x, x_d);
    // the QP's rows at jerk level
    const int nl = static_cast<int>(locked.size()), nh = static_cast<int>(hold.size());
    const int k0 = m + nl + nh;
    if (k0 > n) return {0, 0};
    const double c2 = l1 + l2 + l3, c1 = l1 * l2 + l2 * l3 + l1 * l3, c0 = l1 * l2 * l3;
    Mat Eq(k0, n);
    Vec e(k0);
    Eq.topRows(m) = P3.asDiagonal() * J;
    e.head(m) = h - T3.cwiseProduct(dx) - R3.cwiseProduct(xd) - Q3.cwiseProduct(xdd) -
                P3.cwiseProduct(bias);
    for (int j = 0; j < nl; ++j) {
      const int i = locked[j];
      Eq.row(m + j).setZero();
      Eq(m + j, i) = 1.0;
      e[m + j] = -c2 * qdd[i] - c1 * qd[i] - c0 * (q[i] - q_lock[i]);
    }
    for (int j = 0; j < nh; ++j) {
      const int a = hold[j];
      Eq.row(m + nl + j) = JA.row(a);
      e[m + nl + j] = -bias6[3 + a] - c2 * acc6[3 + a] - c1 * JA.row(a).dot(qd) -
                      c0 * wrap_angle(theta[a] - theta0[a]);
    }
    const int nlow = static_cast<int>(lower.size()) * n;
    if (nlow == 0) return {0, 0};
    Mat A_low(nlow, n);
    Vec b_low(nlow), w_low(nlow);
    for (std::size_t t = 0; t < lower.size(); ++t) {
      const LowerTask &L = lower[t];
      if (L.posture) return {0, 0};  // (a posture task has no order-3 rows)
      const Eigen::Index r = static_cast<Eigen::Index>(t) * n;
      A_low.middleRows(r, n) = (0.5 * (Ts * Ts)) * Mat::Identity(n, n);
      b_low.segment(r, n) = -(qd + Ts * qdd);
      w_low.segment(r, n).setConstant(L.w);
    }
    Vec lb, ub;
    if (has_limits)
      joint_limit_jerk_bounds(q_min, q_max, qd_max, qdd_max, qddd_max, lim_Ts, q, qd, qdd, lb,
                              ub);
    SVec v_eq;
    std::vector<int> active;
    const int answered = solve(Eq, e, A_low, b_low, w_low, lb, ub, v_eq, active);
    if (!answered) return {0, 0};
    // the sliding variable
    Vec S = P3.cwiseProduct(xdd) + Q3.cwiseProduct(xd) + R3.cwiseProduct(dx) +
            T3.cwiseProduct(Ixp) - Ihp;
    const Vec &w = qdd;
    Vec c, sigma;
    if (!sliding(S, w, J, dt, first, answered, c_io, qdd_prev_io, v_eq_prev, qdd_eq, c, sigma))
      return {0, 0};
    // -- committed: the switching function, the torque, the state
    Vec v_smc(n);
    switching_law(switching, sw_K, sw_delta, sw_k1, sw_k2, sta_delta, sta_Ts, sigma, dt, sw_w,
                  sw_fprev, has_fprev, v_smc);
    const Vec v = v_eq + v_smc;
    const Vec tau = ch.torque_for_jerk(q, qd, qdd, x3, v);
    if (ch.difference) ch_qd_prev = meas_qd;
    ch.fm.push(tau, ch_x, ch_line, ch_u_last);
    if (d) pbuf.row(p_i) = v.transpose();
    Ix_io = Ix;
    Ih_io = Ih;
    c_io = c;
    qdd_eq_io = qdd_eq;
    qdd_prev_io = w;
    dx_prev_io = dx_of(x_meas, x_d);
    h_prev_io = h;
    sigma_out = sigma;
    S_out = S;
    v_eq_out = v_eq;
    v_smc_out = v_smc;
    x_out = x;
    tau_out = tau;
    E_out = E;
    qdd_out = qdd;
    for (std::size_t j = 0; j < active.size(); ++j) active_out[j] = active[j];
    return {answered, static_cast<int>(active.size())};
  }
};

}  // namespace opspace_native
