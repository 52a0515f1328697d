// One control period of opspace.plant.Plant, compiled: the same sub-steps, integrators and
// torque channel as Plant.advance on its quiet path (no external wrench, no end stop within
// reach), in the same order of operations. Plant.advance is the reference
// (tests/test_native_plant.py compares the two).
#pragma once

#include "dynamics.hpp"
#include "friction_core.hpp"

#include <cmath>
#include <tuple>

namespace opspace_native {

using BoolVec = Eigen::Matrix<bool, Eigen::Dynamic, 1>;

/// A Rosenbrock-W tableau in the transformed form (opspace.plant.integrators.RosenbrockW).
struct Tableau {
  int stages = 0;
  double gamma = 0.0;
  Mat a, c;      // (stages, stages), strictly lower
  Vec m, alpha;  // (stages,)
};

/// The torque filter's exact zero-order-hold step and its output at fractions of a sub-step
/// (opspace.core.torque_filter.TorqueFilter, opspace.plant.plant._FilterNodes).
struct FilterChannel {
  int order = 0;            // 0: no filter
  Mat Ad;                   // (order, order)
  Vec Bd, C;                // (order,)
  double D = 1.0;
  Vec node_s;               // fractions s of a sub-step with a row
  Mat node_cA;              // (nodes, order): Ad(s h)^T C
  Vec node_gB;              // (nodes,): C Bd(s h) + D
};

/// Stop surfaces of opspace.plant.end_stops.EndStops, for its quiet test.
struct StopSurfaces {
  bool present = false;
  Vec lower, upper;  // q_min - margin, q_max + margin [rad]
  double zone = 0.0;

  /// EndStops.near(q, qd, T).any(): some joint within zone + 2 T |qd| of a surface.
  bool near_any(const Vec &q, const Vec &qd, double T) const {
    if (!present) return false;
    for (Eigen::Index i = 0; i < q.size(); ++i) {
      const double pen = std::max(q[i] - upper[i], lower[i] - q[i]);
      if (pen > -(zone + 2.0 * T * std::abs(qd[i]))) return true;
    }
    return false;
  }
};

struct PlantCore {
  Dynamics dyn;
  Tableau ros34, ros2;
  bool has_friction = false;
  Friction friction;
  FilterChannel filt;
  bool saturate = true;
  Vec effort_max;
  StopSurfaces stops;

  // per period
  Vec u_, direct_;
  bool has_direct_ = false;
  RowMat x0_;        // filter state at the sub-step's start (n, order)
  Vec tau_a_, tau_b_;
  BoolVec saturated_;
  long kinks_ = 0;
  // workspace (sized once)
  Mat taus_;                      // (n, max stages): motor torque per stage
  Mat U_, V_;                     // stages (max stages, 2n); stage velocities (max + 1, n)
  Mat B_, W_, WiB_;               // (n, n)
  Vec y_, ACa_, ACc_, qi_, vi_, gf_, acc_, Fq_, Fv_, WF_, Dd_, fr_, tmp_;
  Vec k1_, k2_, k3_, k4_, q2_, v2_, q3_, v3_, q4_, v4_;
  Eigen::LLT<Mat> llt_;

  PlantCore(Dynamics dynamics, Tableau ros34_, Tableau ros2_, bool friction_on, Friction fr,
            FilterChannel fc, bool saturate_, Vec effort, StopSurfaces surfaces)
      : dyn(std::move(dynamics)), ros34(std::move(ros34_)), ros2(std::move(ros2_)),
        has_friction(friction_on), friction(std::move(fr)), filt(std::move(fc)),
        saturate(saturate_), effort_max(std::move(effort)), stops(std::move(surfaces)) {
    const int n = dyn.n;
    const int st = std::max(ros34.stages, ros2.stages);
    taus_.resize(n, std::max(st, 3));
    U_.resize(st, 2 * n);
    V_.resize(st + 1, n);
    B_.resize(n, n);
    W_.resize(n, n);
    WiB_.resize(n, n);
    for (Vec *v : {&ACa_, &ACc_, &y_}) v->resize(2 * n);
    for (Vec *v : {&qi_, &vi_, &gf_, &acc_, &Fq_, &Fv_, &WF_, &Dd_, &fr_, &tmp_, &k1_, &k2_,
                   &k3_, &k4_, &q2_, &v2_, &q3_, &v3_, &q4_, &v4_, &tau_a_, &tau_b_})
      v->resize(n);
    llt_ = Eigen::LLT<Mat>(n);
  }

  /// Saturation and the robot controller's torque, in place (Plant._motor_torque's end).
  void finish_torque(Eigen::Ref<Vec> tau) {
    if (has_direct_) tau += direct_;
    if (saturate) {
      for (Eigen::Index i = 0; i < tau.size(); ++i) {
        if (std::abs(tau[i]) > effort_max[i]) saturated_[i] = true;
        tau[i] = std::min(std::max(tau[i], -effort_max[i]), effort_max[i]);
      }
    }
  }

  /// Motor torque from the filter's present state ``x`` (Plant._motor_torque(u)).
  void motor_torque_now(const RowMat &x, Vec &out) {
    if (filt.order == 0)
      out = u_;
    else
      out.noalias() = x * filt.C + filt.D * u_;
    finish_torque(out);
  }

  /// Motor torque at the fraction ``s`` of the sub-step (Plant._motor_torque(u, s)).
  void motor_torque_at(double s, Eigen::Ref<Vec> out) {
    for (Eigen::Index j = 0; j < filt.node_s.size(); ++j) {
      if (filt.node_s[j] == s) {
        out.noalias() = x0_ * filt.node_cA.row(j).transpose();
        out += filt.node_gB[j] * u_;
        finish_torque(out);
        return;
      }
    }
    throw std::runtime_error("PlantCore: no filter row for a stage at this fraction");
  }

  /// Plant._torques: columns of taus_, the motor torque at ``s0 + a (s1 - s0)`` per node ``a``.
  template <typename Nodes>
  void torques(double s0, double s1, const Nodes &nodes) {
    for (Eigen::Index i = 0; i < nodes.size(); ++i) {
      if (filt.order == 0) {
        taus_.col(i) = tau_a_;
        continue;
      }
      const double a = nodes[i];
      const double s = a == 0.0 ? s0 : (a == 1.0 ? s1 : s0 + a * (s1 - s0));
      if (s == 0.0)
        taus_.col(i) = tau_a_;
      else if (s == 1.0)
        taus_.col(i) = tau_b_;
      else {
        motor_torque_at(s, tmp_);
        taus_.col(i) = tmp_;
      }
    }
  }

  /// Plant._rk4 without stops or wrench: classical RK4 over [s0, s1] of the sub-step h.
  void rk4(Vec &q, Vec &qd, double s0, double s1, double hsub) {
    const double h = (s1 - s0) * hsub;
    const Eigen::Vector3d nodes(0.0, 0.5, 1.0);
    torques(s0, s1, nodes);
    const double hh = 0.5 * h;
    k1_ = dyn.aba(q, qd, taus_.col(0));
    q2_ = q + hh * qd;
    v2_ = qd + hh * k1_;
    k2_ = dyn.aba(q2_, v2_, taus_.col(1));
    q3_ = q + hh * v2_;
    v3_ = qd + hh * k2_;
    k3_ = dyn.aba(q3_, v3_, taus_.col(1));
    q4_ = q + h * v3_;
    v4_ = qd + h * k3_;
    k4_ = dyn.aba(q4_, v4_, taus_.col(2));
    const double h6 = h / 6.0;
    q += h6 * (qd + 2.0 * (v2_ + v3_) + v4_);
    qd += h6 * (k1_ + 2.0 * (k2_ + k3_) + k4_);
  }

  /// Plant._rosenbrock without stops or wrench, with friction; returns the kink flag.
  bool rosenbrock(const Tableau &R, Vec &q, Vec &qd, double s0, double s1, double hsub) {
    const int n = dyn.n;
    const double h = (s1 - s0) * hsub;
    torques(s0, s1, R.alpha);
    const double gh = R.gamma * h;
    dyn.mass_matrix_into(q, B_);
    Dd_ = friction.dtorque_dqd(qd).cwiseMax(0.0);
    W_ = B_;
    W_.diagonal() += gh * Dd_;
    llt_.compute(W_);
    WiB_ = llt_.solve(B_);
    y_ << q, qd;
    for (int i = 0; i < R.stages; ++i) {
      if (i == 0) {
        qi_ = q;
        vi_ = qd;
      } else {
        ACa_.setZero();
        ACc_.setZero();
        for (int j = 0; j < i; ++j) {
          ACa_ += R.a(i, j) * U_.row(j).transpose();
          ACc_ += (R.c(i, j) / h) * U_.row(j).transpose();
        }
        qi_ = y_.head(n) + ACa_.head(n);
        vi_ = y_.tail(n) + ACa_.tail(n);
      }
      friction.torque_into(qi_, vi_, fr_);
      gf_ = taus_.col(i) - fr_;
      acc_ = dyn.aba(qi_, vi_, gf_);
      Fq_ = vi_;
      Fv_ = acc_;
      if (i > 0) {
        Fq_ += ACc_.head(n);
        Fv_ += ACc_.tail(n);
      }
      WF_.noalias() = WiB_ * Fv_;
      U_.row(i).head(n) = (gh * Fq_ + (gh * gh) * WF_).transpose();
      U_.row(i).tail(n) = (gh * WF_).transpose();
      V_.row(i) = vi_.transpose();
    }
    for (int i = 0; i < R.stages; ++i) y_ += R.m[i] * U_.row(i).transpose();
    q = y_.head(n);
    qd = y_.tail(n);
    V_.row(R.stages) = qd.transpose();
    for (int j = 0; j < n; ++j) {
      const bool in0 = std::abs(V_(0, j)) < friction.qd_th[j];
      for (int i = 1; i <= R.stages; ++i)
        if ((std::abs(V_(i, j)) < friction.qd_th[j]) != in0) return true;
    }
    return false;
  }

  /// Plant._w_piece: ROS34PW2, redone as two ROS2 half-steps where a band edge was crossed.
  void w_piece(Vec &q, Vec &qd, double s0, double s1, double hsub) {
    Vec q1 = q, v1 = qd;
    if (!rosenbrock(ros34, q1, v1, s0, s1, hsub)) {
      q.swap(q1);
      qd.swap(v1);
      return;
    }
    ++kinks_;
    const double sm = 0.5 * (s0 + s1);
    rosenbrock(ros2, q, qd, s0, sm, hsub);
    rosenbrock(ros2, q, qd, sm, s1, hsub);
  }

  /// One period: Plant.advance after the delay line, on its quiet path. ``u`` is the
  /// delayed command, ``direct`` the robot controller's torque (empty: none), ``x`` the
  /// filter state (n, order). Writes the new q, qd and filter state, the period's mean motor
  /// torque and the joints saturated at some stage into the ``*_out`` arrays (numpy arrays
  /// the caller allocated: nothing is copied back); returns the ROS34PW2 steps redone.
  long advance(const Eigen::Ref<const Vec> &q_in, const Eigen::Ref<const Vec> &qd_in,
               const Eigen::Ref<const Vec> &u, const Eigen::Ref<const Vec> &direct,
               const Eigen::Ref<const RowMat> &x_in, Eigen::Ref<Vec> q_out,
               Eigen::Ref<Vec> qd_out, Eigen::Ref<RowMat> x_out, Eigen::Ref<Vec> tau_out,
               Eigen::Ref<BoolVec> sat_out, double hsub, int substeps) {
    const int n = dyn.n;
    if (q_in.size() != n || qd_in.size() != n || u.size() != n || effort_max.size() != n ||
        q_out.size() != n || qd_out.size() != n || tau_out.size() != n || sat_out.size() != n)
      throw std::invalid_argument("PlantCore.advance: every vector needs one entry per joint");
    if (x_in.rows() != n || x_in.cols() != filt.order || x_out.rows() != n ||
        x_out.cols() != filt.order)
      throw std::invalid_argument("PlantCore.advance: filter state must be (n, order)");
    if (direct.size() != 0 && direct.size() != n)
      throw std::invalid_argument("PlantCore.advance: direct needs one entry per joint");
    Vec q = q_in, qd = qd_in;
    RowMat x = x_in;
    u_ = u;
    has_direct_ = direct.size() > 0;
    direct_ = direct;
    saturated_ = BoolVec::Constant(n, false);
    kinks_ = 0;
    Vec tau_sum = Vec::Zero(n);
    motor_torque_now(x, tau_b_);
    for (int k = 0; k < substeps; ++k) {
      tau_a_ = tau_b_;
      if (filt.order > 0) {
        x0_ = x;
        x.noalias() = x0_ * filt.Ad.transpose();
        x += u_ * filt.Bd.transpose();
        motor_torque_now(x, tau_b_);
      }
      tau_sum += 0.5 * (tau_a_ + tau_b_);
      if (has_friction)
        w_piece(q, qd, 0.0, 1.0, hsub);
      else
        rk4(q, qd, 0.0, 1.0, hsub);
    }
    q_out = q;
    qd_out = qd;
    x_out = x;
    tau_out = tau_sum / substeps;
    sat_out = saturated_;
    return kinks_;
  }
};

}  // namespace opspace_native
