// Bindings of the joint-space SMC's kernel (joint_smc_core.hpp), in their own translation unit.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>

#include "joint_smc_core.hpp"

#include <algorithm>
#include <stdexcept>

namespace nb = nanobind;
using namespace opspace_native;

namespace {

/// The order-3 kernel's channel and its state arrays for the kernel's n joints (checked here:
/// the kernels index them unchecked).
void channel_ok(const JointSMCKernel &k, const ChannelCore &ch, const Eigen::Ref<RowMat> &x,
                const Eigen::Ref<RowMat> &line, const Eigen::Ref<Vec> &u_last,
                const Eigen::Ref<Vec> &qd_prev) {
  const int n = k.p.n;
  const FilterModel &f = ch.fm;
  if (k.p.order != 3 || ch.fl.dyn->n != n || x.rows() != n || x.cols() != f.Ad.rows() ||
      line.cols() != n || line.rows() < std::max(f.d, 1) || u_last.size() != n ||
      qd_prev.size() != n || ch.fl.inv_alpha_v.size() != n)
    throw std::invalid_argument(
        "JointSMCKernel: the order-3 kernel, a channel of its n joints and the channel's "
        "arrays x (n, order), line (max(d, 1), n), u_last (n,), qd_prev (n,)");
}

}  // namespace

void bind_joint_smc(nb::module_ &m) {
  m.def("joint_reference",
        [](int kind, const Vec &q_start, const Vec &q_final, double duration, double t) {
          Vec q, qd, qdd;
          joint_reference(kind, q_start, q_final, duration, t, q, qd, qdd);
          return nb::make_tuple(q, qd, qdd);
        },
        nb::arg("kind"), nb::arg("q_start"), nb::arg("q_final"), nb::arg("duration"),
        nb::arg("t"),
        "JointReference at t: (q_d, qd_d, qdd_d) (n,) each; kind 0 a step, 1 a quintic.");
  m.def("joint_reference_jerk", &joint_reference_jerk, nb::arg("kind"), nb::arg("q_start"),
        nb::arg("q_final"), nb::arg("duration"), nb::arg("t"),
        "JointReference.jerk at t: qddd_d (n,).");

  nb::class_<JointSMCParams>(m, "JointSMCParams")
      .def(nb::init<>())
      .def_rw("n", &JointSMCParams::n)
      .def_rw("d", &JointSMCParams::d)
      .def_rw("Ts", &JointSMCParams::Ts)
      .def_rw("Bb", &JointSMCParams::Bb)
      .def_rw("Cb", &JointSMCParams::Cb)
      .def_rw("Gb", &JointSMCParams::Gb)
      .def_rw("ismc", &JointSMCParams::ismc)
      .def_rw("pA", &JointSMCParams::pA)
      .def_rw("pBv", &JointSMCParams::pBv)
      .def_rw("ref_kind", &JointSMCParams::ref_kind)
      .def_rw("q_final", &JointSMCParams::q_final)
      .def_rw("ref_duration", &JointSMCParams::ref_duration)
      .def_rw("has_limits", &JointSMCParams::has_limits)
      .def_rw("q_min", &JointSMCParams::q_min)
      .def_rw("q_max", &JointSMCParams::q_max)
      .def_rw("qd_max", &JointSMCParams::qd_max)
      .def_rw("qdd_max", &JointSMCParams::qdd_max)
      .def_rw("lim_Ts", &JointSMCParams::lim_Ts)
      .def_rw("switching", &JointSMCParams::switching)
      .def_rw("sw_K", &JointSMCParams::sw_K)
      .def_rw("sw_delta", &JointSMCParams::sw_delta)
      .def_rw("sw_k1", &JointSMCParams::sw_k1)
      .def_rw("sw_k2", &JointSMCParams::sw_k2)
      .def_rw("sta_delta", &JointSMCParams::sta_delta)
      .def_rw("sta_Ts", &JointSMCParams::sta_Ts)
      .def_rw("inverse_dynamics", &JointSMCParams::inverse_dynamics)
      .def_rw("friction_comp", &JointSMCParams::friction_comp)
      .def_rw("fc", &JointSMCParams::fc)
      .def_rw("n_scale", &JointSMCParams::n_scale)
      .def_rw("order", &JointSMCParams::order)
      .def_rw("T3", &JointSMCParams::T3)
      .def_rw("qddd_max", &JointSMCParams::qddd_max)
      .def_rw("channel_torque", &JointSMCParams::channel_torque);

  nb::class_<JointSMCState>(m, "JointSMCState")
      .def(nb::init<>())
      .def("reset", &JointSMCState::reset, nb::arg("params"), nb::arg("q0"))
      .def_rw("Iq", &JointSMCState::Iq)
      .def_rw("Iref", &JointSMCState::Iref)
      .def_rw("c", &JointSMCState::c)
      .def_rw("q_prev", &JointSMCState::q_prev)
      .def_rw("qr_prev", &JointSMCState::qr_prev)
      .def_rw("cut_prev", &JointSMCState::cut_prev)
      .def_rw("has_cut_prev", &JointSMCState::has_cut_prev)
      .def_rw("first", &JointSMCState::first)
      .def_rw("q_start", &JointSMCState::q_start)
      .def_rw("pbuf", &JointSMCState::pbuf)
      .def_rw("p_i", &JointSMCState::p_i)
      .def_rw("sw_w", &JointSMCState::sw_w)
      .def_rw("sw_fprev", &JointSMCState::sw_fprev)
      .def_rw("has_fprev", &JointSMCState::has_fprev)
      .def_rw("sigma", &JointSMCState::sigma)
      .def_rw("v_eq", &JointSMCState::v_eq)
      .def_rw("v_smc", &JointSMCState::v_smc)
      .def_rw("v", &JointSMCState::v)
      .def_rw("q_pred", &JointSMCState::q_pred)
      .def_rw("qd_pred", &JointSMCState::qd_pred)
      .def_rw("q_d", &JointSMCState::q_d)
      .def_rw("tau", &JointSMCState::tau)
      .def_rw("clipped", &JointSMCState::clipped)
      .def_rw("v_eq_free", &JointSMCState::v_eq_free)
      .def_rw("qdd_pred", &JointSMCState::qdd_pred)
      .def_rw("x3", &JointSMCState::x3);

  nb::class_<JointSMCKernel>(m, "JointSMCKernel")
      .def(nb::init<Dynamics &>(), nb::arg("dynamics"), nb::keep_alive<1, 2>(),
           "The joint-space SMC's step on the belief's compiled twin (shared, kept alive).")
      .def_rw("params", &JointSMCKernel::p)
      .def("surface", &JointSMCKernel::surface, nb::arg("state"), nb::arg("t"), nb::arg("q"),
           nb::arg("qd"), nb::arg("dt"), "The step up to the switching law (into state).")
      .def("finish", &JointSMCKernel::finish, nb::arg("state"), nb::arg("q"), nb::arg("v_smc"),
           "The step from the switching law's v_smc on (into state).")
      .def("step", &JointSMCKernel::step, nb::arg("state"), nb::arg("t"), nb::arg("q"),
           nb::arg("qd"), nb::arg("dt"), "One whole step with the compiled switching law.")
      .def("step_into",
           [](const JointSMCKernel &k, JointSMCState &s, double t, const VecRef &q,
              const VecRef &qd, double dt,
              Eigen::Ref<RowMat> signals, Eigen::Ref<Vec> tau) {
             const int n = k.p.n;
             if (signals.rows() != 5 || signals.cols() != n || tau.size() != n)
               throw std::invalid_argument("JointSMCKernel.step_into: signals (5, n), tau (n,)");
             k.step(s, t, q, qd, dt);
             signals.row(0) = s.sigma.transpose();
             signals.row(1) = s.v_eq.transpose();
             signals.row(2) = s.v_smc.transpose();
             signals.row(3) = s.q_pred.transpose();
             signals.row(4) = s.q_d.transpose();
             tau = s.tau;
             return s.clipped;
           },
           nb::arg("state"), nb::arg("t"), nb::arg("q"), nb::arg("qd"), nb::arg("dt"),
           nb::arg("signals").noconvert(), nb::arg("tau").noconvert(),
           "step, its signals (rows sigma, v_eq, v_smc, q_pred, q_d) and torque (by inverse "
           "dynamics) written into the arrays given; returns whether a joint limit cut v_eq.")
      .def("surface3",
           [](const JointSMCKernel &k, JointSMCState &s, ChannelCore &ch, Eigen::Ref<RowMat> x,
              Eigen::Ref<RowMat> line, Eigen::Ref<Vec> u_last, Eigen::Ref<Vec> qd_prev,
              bool first, double t, const VecRef &q, const VecRef &qd, double dt) {
             channel_ok(k, ch, x, line, u_last, qd_prev);
             k.surface3(s, ch, {x, line, u_last, qd_prev, first}, t, q, qd, dt);
           },
           nb::arg("state"), nb::arg("channel"), nb::arg("x").noconvert(),
           nb::arg("line").noconvert(), nb::arg("u_last").noconvert(),
           nb::arg("qd_prev").noconvert(), nb::arg("first"), nb::arg("t"), nb::arg("q"),
           nb::arg("qd"), nb::arg("dt"),
           "Order 3's step up to the switching law (into state; the channel's measured "
           "difference remembered in qd_prev).")
      .def("finish3",
           [](const JointSMCKernel &k, JointSMCState &s, ChannelCore &ch, Eigen::Ref<RowMat> x,
              Eigen::Ref<RowMat> line, Eigen::Ref<Vec> u_last, Eigen::Ref<Vec> qd_prev,
              const VecRef &q, const Vec &v_smc) {
             channel_ok(k, ch, x, line, u_last, qd_prev);
             k.finish3(s, ch, {x, line, u_last, qd_prev, false}, q, v_smc);
           },
           nb::arg("state"), nb::arg("channel"), nb::arg("x").noconvert(),
           nb::arg("line").noconvert(), nb::arg("u_last").noconvert(),
           nb::arg("qd_prev").noconvert(), nb::arg("q"), nb::arg("v_smc"),
           "Order 3's step from v_smc on (into state; with channel_torque the torque and its "
           "push into the channel's arrays).")
      .def("step3_into",
           [](const JointSMCKernel &k, JointSMCState &s, ChannelCore &ch, Eigen::Ref<RowMat> x,
              Eigen::Ref<RowMat> line, Eigen::Ref<Vec> u_last, Eigen::Ref<Vec> qd_prev,
              bool first, double t, const VecRef &q, const VecRef &qd, double dt,
              Eigen::Ref<RowMat> signals, Eigen::Ref<Vec> tau) {
             const int n = k.p.n;
             if (signals.rows() != 6 || signals.cols() != n || tau.size() != n)
               throw std::invalid_argument("JointSMCKernel.step3_into: signals (6, n), tau (n,)");
             channel_ok(k, ch, x, line, u_last, qd_prev);
             k.step3(s, ch, {x, line, u_last, qd_prev, first}, t, q, qd, dt);
             signals.row(0) = s.sigma.transpose();
             signals.row(1) = s.v_eq.transpose();
             signals.row(2) = s.v_smc.transpose();
             signals.row(3) = s.q_pred.transpose();
             signals.row(4) = s.q_d.transpose();
             signals.row(5) = s.qdd_pred.transpose();
             tau = s.tau;
             return s.clipped;
           },
           nb::arg("state"), nb::arg("channel"), nb::arg("x").noconvert(),
           nb::arg("line").noconvert(), nb::arg("u_last").noconvert(),
           nb::arg("qd_prev").noconvert(), nb::arg("first"), nb::arg("t"), nb::arg("q"),
           nb::arg("qd"), nb::arg("dt"), nb::arg("signals").noconvert(),
           nb::arg("tau").noconvert(),
           "step3 (the torque by the channel's law), its signals (rows sigma, v_eq, v_smc, "
           "q_pred, q_d, qdd_pred) and torque into the arrays given; returns whether a joint "
           "limit cut v_eq.");
}
