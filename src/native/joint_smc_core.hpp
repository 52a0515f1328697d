// The joint-space sliding-mode controller's kernel (opspace.control.joint_smc.JointSMC; docs/
// equations.md §6, §7): parameters (JointSMCParams, constant over a run), the state of a run
// (JointSMCState) and the step that advances it. Per step: the integrals over the measured
// interval, the d-step prediction of the chain (int q, q, qd), the reference at the
// predicted instant (a step or a quintic), the sliding variable (3.3) with its integral-SMC
// offset, the equivalent control cut by the joint limits' acceleration bounds (a clip: the
// closed-form minimiser of the limits' QP, whose cut the offset absorbs), the switching law,
// and the torque by the belief's inverse dynamics (with its friction) or, with a filtered
// channel, the desired acceleration the caller hands to the channel. The 3rd-order law
// (opspace.control.joint_smc3.JointSMC3; docs/equations.md §12.1) is the same kernel at
// order 3: the chain (int q, q, qd, qdd) from the channel's acceleration now, the reference's
// jerk, sigma = P e'' + Q e' + R e + T int(e) and v_eq = qddd_ref - (Q e'' + R e' + T e) / P,
// the jerk bounds' clip, and the torque by the channel's feedback linearisation.
#pragma once

#include "channel_core.hpp"
#include "stack_core.hpp"
#include "switching_core.hpp"

#include <cmath>
#include <stdexcept>

namespace opspace_native {

enum ReferenceKind { REF_STEP = 0, REF_QUINTIC = 1 };

/// JointReference: from ``q_start`` to ``q_final``, a step or a quintic of ``duration`` [s]
/// (zero velocity and acceleration at both ends); q_d [rad], qd_d [rad/s], qdd_d [rad/s^2].
inline void joint_reference(int kind, const Vec &q_start, const Vec &q_final, double duration,
                            double t, Vec &q, Vec &qd, Vec &qdd) {
  const Eigen::Index n = q_final.size();
  if (q_start.size() != n) throw std::invalid_argument("joint_reference: q_start (n,)");
  if (kind == REF_STEP) {
    q = q_final;
    qd.setZero(n);
    qdd.setZero(n);
    return;
  }
  const Vec dq = q_final - q_start;
  const double T = duration;
  const double s = std::min(std::max(t / T, 0.0), 1.0);
  const double p = 10 * std::pow(s, 3) - 15 * std::pow(s, 4) + 6 * std::pow(s, 5);
  const bool inside = 0 < s && s < 1;
  const double pd =
      inside ? (30 * std::pow(s, 2) - 60 * std::pow(s, 3) + 30 * std::pow(s, 4)) / T : 0.0;
  const double pdd = inside ? (60 * s - 180 * std::pow(s, 2) + 120 * std::pow(s, 3)) /
                                  std::pow(T, 2)
                            : 0.0;
  q = q_start + p * dq;
  qd = pd * dq;
  qdd = pdd * dq;
}

/// The reference's jerk qddd_d [rad/s^3] (n,) at t: zero for a step and outside (0, T).
inline Vec joint_reference_jerk(int kind, const Vec &q_start, const Vec &q_final,
                                double duration, double t) {
  const Eigen::Index n = q_final.size();
  if (q_start.size() != n) throw std::invalid_argument("joint_reference: q_start (n,)");
  const double T = duration, s = t / T;
  if (kind == REF_STEP || !(0 < s && s < 1)) return Vec::Zero(n);
  return ((60 - 360 * s + 360 * std::pow(s, 2)) / std::pow(T, 3)) * (q_final - q_start);
}

struct JointSMCParams {
  int n = 0, d = 0;  // joints; the known delay the prediction covers [steps]
  double Ts = 0.0;   // nominal period [s]
  Vec Bb, Cb, Gb;    // the desired joint impedance (n,) each
  bool ismc = true;  // integral SMC: sigma(0) = 0
  Mat pA;            // the chain predictor's step (3, 3) and input column (3,)
  Vec pBv;
  int ref_kind = REF_STEP;  // the reference
  Vec q_final;
  double ref_duration = 1.0;
  bool has_limits = false;  // the joint limits' acceleration bounds (JointLimits.bounds)
  Vec q_min, q_max, qd_max, qdd_max;
  double lim_Ts = 0.0;
  int switching = SW_NONE;  // the switching law and its gains (n,) each
  Vec sw_K, sw_delta, sw_k1, sw_k2;
  double sta_delta = 0.1, sta_Ts = 0.0;  // the super-twisting's smoothing and its period [s]
  bool inverse_dynamics = true;  // the torque here; false: the caller's channel takes v
  bool friction_comp = false;    // the belief's friction at the predicted state
  Friction fc;
  double n_scale = 1.0;  // N_hat = n_scale N
  // order 3 (JointSMC3): Bb, Cb, Gb are P, Q, R and T3 is T; pA (4, 4), pBv (4,); the jerk
  // bounds' qddd_max; the torque by the channel's law (analytic rate terms) or, without
  // channel_torque, the caller's
  int order = 2;
  Vec T3, qddd_max;
  bool channel_torque = true;
};

struct JointSMCState {
  Vec Iq, Iref, c;          // int q [rad s], int q_ref, the ISMC offset
  Vec q_prev, qr_prev;      // this step's integrands, integrated at the next step
  Vec cut_prev;             // v_eq - v_eq* of the last step (the anti-windup's integrand)
  bool has_cut_prev = false, first = true;
  Vec q_start;              // the reference's start
  RowMat pbuf;              // the predictor's ring of commands (max(d, 1), n)
  int p_i = 0;
  Vec sw_w, sw_fprev;       // the super-twisting integral and last f
  bool has_fprev = false;
  // this step's outputs (qdd_pred, x3: order 3's predicted acceleration and filtered torque)
  Vec sigma, v_eq, v_smc, v, q_pred, qd_pred, q_d, tau, qdd_pred, x3;
  bool clipped = false;     // a joint limit cut v_eq
  Vec v_eq_free;            // v_eq before the cut
  // a step's workspace (no allocation per step once sized; not part of the run's state)
  Mat z;
  Vec Iq_pred, Iref_pred, qd_d, qdd_d, e, ed, lb, ub, cut;

  void reset(const JointSMCParams &p, const Vec &q0) {
    const int n = p.n;
    Iq.setZero(n);
    Iref.setZero(n);
    c.setZero(n);
    q_prev.setZero(n);
    qr_prev.setZero(n);
    cut_prev.setZero(n);
    has_cut_prev = false;
    first = true;
    q_start = q0;
    pbuf.setZero(std::max(p.d, 1), n);
    p_i = 0;
    sw_w.setZero(n);
    sw_fprev.setZero(n);
    has_fprev = false;
    for (Vec *a : {&sigma, &v_eq, &v_smc, &v, &q_pred, &qd_pred, &q_d, &tau, &v_eq_free,
                   &qdd_pred, &x3})
      a->setZero(n);
    clipped = false;
  }
};

struct JointSMCKernel {
  Dynamics *dyn = nullptr;  // the belief's twin (shared, kept alive)
  JointSMCParams p;

  explicit JointSMCKernel(Dynamics &dynamics) : dyn(&dynamics) { p.n = dyn->n; }

  // -- the parts both orders share ------------------------------------------------------

  /// The integrals over the measured interval since the last step (int q, int q_ref, the
  /// anti-windup's move of the offset c by dt Bb (v_eq - v_eq*)).
  void advance_integrals(JointSMCState &s, const VecRef &meas_q, const VecRef &meas_qd,
                         double dt) const {
    const int n = p.n;
    if (meas_q.size() != n || meas_qd.size() != n || s.Iq.size() != n)
      throw std::invalid_argument("JointSMCKernel: q, qd (n,) and a reset state");
    if (!s.first) {
      s.Iq += dt * s.q_prev;
      s.Iref += dt * s.qr_prev;
      if (s.has_cut_prev) s.c += dt * p.Bb.cwiseProduct(s.cut_prev);
    }
  }

  /// The chain z (its rows: int q, q, qd[, qdd]) d steps ahead (ChainPredictor.predict),
  /// into the state's predicted int q, q, qd (and qdd with four rows).
  void predict_chain(JointSMCState &s) const {
    Mat &z = s.z;
    for (int j = 0; j < p.d; ++j)
      z = Mat(p.pA * z + p.pBv * s.pbuf.row((s.p_i + j) % p.d));
    s.Iq_pred = z.row(0).transpose();
    s.q_pred = z.row(1).transpose();
    s.qd_pred = z.row(2).transpose();
    if (z.rows() > 3) s.qdd_pred = z.row(3).transpose();
  }

  /// The reference at the predicted instant t + d Ts (q_d, qd_d, qdd_d), its integral over
  /// the d steps to it (Iref_pred) and the reference now (qr_prev: this step's integrand).
  void reference_ahead(JointSMCState &s, double t) const {
    const int d = p.d;
    s.Iref_pred = s.Iref;
    Vec &qr = s.q_d, &qdr = s.qd_d, &qddr = s.qdd_d, &qr_now = s.qr_prev;
    for (int j = 0; j < d; ++j) {
      joint_reference(p.ref_kind, s.q_start, p.q_final, p.ref_duration, t + j * p.Ts, qr, qdr,
                      qddr);
      s.Iref_pred += p.Ts * qr;
    }
    if (d) {
      joint_reference(p.ref_kind, s.q_start, p.q_final, p.ref_duration, t, qr_now, qdr, qddr);
    }
    joint_reference(p.ref_kind, s.q_start, p.q_final, p.ref_duration, t + d * p.Ts, qr, qdr,
                    qddr);
    if (!d) qr_now = qr;
  }

  /// The integral SMC's offset (sigma(0) = 0 at the first step) added to sigma, and v_eq
  /// cut by the bounds s.lb, s.ub where ``bounded`` (a clip: the closed-form minimiser of
  /// the limits' QP, whose cut the offset absorbs at the next step).
  void offset_and_cut(JointSMCState &s, bool bounded) const {
    if (s.first) {
      s.first = false;
      if (p.ismc) s.c = -s.sigma;
    }
    s.sigma += s.c;
    s.v_eq_free = s.v_eq;
    s.clipped = false;
    if (bounded) {
      s.cut = s.v_eq.cwiseMax(s.lb).cwiseMin(s.ub);
      s.clipped = (s.cut.array() != s.v_eq.array()).any();
      s.cut_prev = s.v_eq - s.cut;
      s.has_cut_prev = true;
      s.v_eq = s.cut;
    }
  }

  /// v = v_eq + v_smc, and the command into the predictor's ring and this step's q
  /// integrand (after the torque).
  void command(JointSMCState &s, const Vec &v_smc) const {
    if (v_smc.size() != p.n) throw std::invalid_argument("JointSMCKernel: v_smc (n,)");
    s.v_smc = v_smc;
    s.v = s.v_eq + v_smc;
  }
  /// The compiled switching law on sigma into s.v_smc (its state advanced).
  void switch_law(JointSMCState &s, double dt) const {
    switching_law(p.switching, p.sw_K, p.sw_delta, p.sw_k1, p.sw_k2, p.sta_delta, p.sta_Ts,
                  s.sigma, dt, s.sw_w, s.sw_fprev, s.has_fprev, s.v_smc);
    if (p.switching == SW_STA || p.switching == SW_SMOOTH_STA) s.has_fprev = true;
  }

  void record(JointSMCState &s, const VecRef &meas_q) const {
    if (p.d) {
      s.pbuf.row(s.p_i) = s.v.transpose();
      s.p_i = (s.p_i + 1) % p.d;
    }
    s.q_prev = meas_q;
  }

  // -- order 2 -----------------------------------------------------------------------------

  /// The step up to the switching law: the integrals, the prediction, the reference, sigma
  /// (with its offset) and v_eq (cut by the limits) into ``s``.
  void surface(JointSMCState &s, double t, const VecRef &meas_q, const VecRef &meas_qd,
               double dt) const {
    advance_integrals(s, meas_q, meas_qd, dt);
    s.z.resize(3, p.n);
    s.z.row(0) = s.Iq.transpose();
    s.z.row(1) = meas_q.transpose();
    s.z.row(2) = meas_qd.transpose();
    predict_chain(s);
    reference_ahead(s, t);
    const Vec &q = s.q_pred, &qd = s.qd_pred;
    s.e = q - s.q_d;
    s.ed = qd - s.qd_d;
    s.sigma = p.Bb.cwiseProduct(s.ed) + p.Cb.cwiseProduct(s.e) +
              p.Gb.cwiseProduct(s.Iq_pred - s.Iref_pred);
    s.v_eq = s.qdd_d - (p.Cb.cwiseProduct(s.ed) + p.Gb.cwiseProduct(s.e)).cwiseQuotient(p.Bb);
    if (p.has_limits)
      joint_limit_bounds(p.q_min, p.q_max, p.qd_max, p.qdd_max, p.lim_Ts, q, qd, s.lb, s.ub);
    offset_and_cut(s, p.has_limits);
  }

  /// The step from the switching law's ``v_smc`` on: v = v_eq + v_smc, the torque (with
  /// inverse_dynamics), the command into the predictor's ring, this step's integrands.
  void finish(JointSMCState &s, const VecRef &meas_q, const Vec &v_smc) const {
    command(s, v_smc);
    if (p.inverse_dynamics) {
      s.tau = dyn->inverse_dynamics(s.q_pred, s.qd_pred, s.v, p.n_scale);
      if (p.friction_comp) s.tau += p.fc.torque(s.q_pred, s.qd_pred);
    }
    record(s, meas_q);
  }

  // -- order 3 -----------------------------------------------------------------------------

  /// The channel's state arrays, the caller's (FilterEstimate's and the channel's).
  struct ChannelState {
    Eigen::Ref<RowMat> x, line;
    Eigen::Ref<Vec> u_last, qd_prev;
    bool first;
  };

  /// Order 3's step up to the switching law (JointSMC3's surface and the limits' cut).
  void surface3(JointSMCState &s, ChannelCore &ch, const ChannelState &cs, double t,
                const VecRef &meas_q, const VecRef &meas_qd, double dt) const {
    advance_integrals(s, meas_q, meas_qd, dt);
    // the acceleration now: the measured difference (remembered) or the model's under x3 now
    const Vec qdd_now =
        ch.difference ? ch.measured_acceleration(meas_qd, dt, cs.first, cs.qd_prev)
                      : ch.fl.acceleration(meas_q, meas_qd, ch.fm.x3_now(cs.x, cs.line,
                                                                         cs.u_last));
    s.z.resize(4, p.n);
    s.z.row(0) = s.Iq.transpose();
    s.z.row(1) = meas_q.transpose();
    s.z.row(2) = meas_qd.transpose();
    s.z.row(3) = qdd_now.transpose();
    predict_chain(s);
    s.x3 = ch.fm.predict_x3(cs.x, cs.line, cs.u_last);
    reference_ahead(s, t);
    const Vec &q = s.q_pred, &qd = s.qd_pred, &qdd = s.qdd_pred;
    s.e = q - s.q_d;
    s.ed = qd - s.qd_d;
    const Vec edd = qdd - s.qdd_d;
    s.sigma = p.Bb.cwiseProduct(edd) + p.Cb.cwiseProduct(s.ed) + p.Gb.cwiseProduct(s.e) +
              p.T3.cwiseProduct(s.Iq_pred - s.Iref_pred);
    s.v_eq = joint_reference_jerk(p.ref_kind, s.q_start, p.q_final, p.ref_duration,
                                  t + p.d * p.Ts) -
             (p.Cb.cwiseProduct(edd) + p.Gb.cwiseProduct(s.ed) + p.T3.cwiseProduct(s.e))
                 .cwiseQuotient(p.Bb);
    if (p.has_limits)
      joint_limit_jerk_bounds(p.q_min, p.q_max, p.qd_max, p.qdd_max, p.qddd_max, p.lim_Ts, q,
                              qd, qdd, s.lb, s.ub);
    offset_and_cut(s, p.has_limits);
  }

  /// Order 3's step from v_smc on: v, the torque by the channel's law and its push (with
  /// channel_torque), the command into the predictor's ring, this step's integrands.
  void finish3(JointSMCState &s, ChannelCore &ch, const ChannelState &cs, const VecRef &meas_q,
               const Vec &v_smc) const {
    command(s, v_smc);
    if (p.channel_torque) {
      s.tau = ch.torque_for_jerk(s.q_pred, s.qd_pred, s.qdd_pred, s.x3, s.v);
      ch.fm.push(s.tau, cs.x, cs.line, cs.u_last);
    }
    record(s, meas_q);
  }

  /// One whole order-3 step with the compiled switching law.
  void step3(JointSMCState &s, ChannelCore &ch, const ChannelState &cs, double t,
             const VecRef &meas_q, const VecRef &meas_qd, double dt) const {
    surface3(s, ch, cs, t, meas_q, meas_qd, dt);
    switch_law(s, dt);
    finish3(s, ch, cs, meas_q, s.v_smc);
  }

  /// One whole step with the compiled switching law.
  void step(JointSMCState &s, double t, const VecRef &meas_q, const VecRef &meas_qd,
            double dt) const {
    surface(s, t, meas_q, meas_qd, dt);
    switch_law(s, dt);
    finish(s, meas_q, s.v_smc);
  }
};

}  // namespace opspace_native
