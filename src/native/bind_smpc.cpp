// Bindings of the op-space SMPC's compiled step (smpc_core.hpp), in their own translation unit.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/pair.h>

#include "smpc_core.hpp"

namespace nb = nanobind;
using namespace opspace_native;

void bind_smpc(nb::module_ &m) {
  nb::class_<SMPCCore>(m, "SMPCCore")
      .def(nb::init<Dynamics &>(), nb::arg("dynamics"), nb::keep_alive<1, 2>(),
           "The op-space SMPC's step on the belief's compiled twin (shared, kept alive).")
      .def("set_channel", &SMPCCore::set_channel, nb::arg("channel"), nb::keep_alive<1, 2>(),
           "Torques through this filtered channel's step (kept alive).")
      .def("clear_channel", &SMPCCore::clear_channel)
      .def_ro("n", &SMPCCore::n)
      .def_rw("m", &SMPCCore::m)
      .def_rw("d", &SMPCCore::d)
      .def_rw("Ts", &SMPCCore::Ts)
      .def_rw("idx", &SMPCCore::idx)
      .def_rw("position_only", &SMPCCore::position_only)
      .def_rw("Rref", &SMPCCore::Rref)
      .def_rw("Q1", &SMPCCore::Q1)
      .def("add_velocity_task", &SMPCCore::add_velocity_task, nb::arg("w"),
           "the lower level's next task: the joint-velocity task (rows Ts I, -qd), weight w")
      .def("add_posture_task", &SMPCCore::add_posture_task, nb::arg("q_p"), nb::arg("kp"),
           nb::arg("kd"), nb::arg("w"),
           "the lower level's next task: a posture task (rows I, -kd qd - kp (q - q_p)), "
           "weight w")
      .def_rw("pA", &SMPCCore::pA)
      .def_rw("pBv", &SMPCCore::pBv)
      .def_rw("locked", &SMPCCore::locked)
      .def_rw("hold", &SMPCCore::hold)
      .def_rw("l1", &SMPCCore::l1)
      .def_rw("l2", &SMPCCore::l2)
      .def_rw("has_limits", &SMPCCore::has_limits)
      .def_rw("q_min", &SMPCCore::q_min)
      .def_rw("q_max", &SMPCCore::q_max)
      .def_rw("qd_max", &SMPCCore::qd_max)
      .def_rw("qdd_max", &SMPCCore::qdd_max)
      .def_rw("lim_Ts", &SMPCCore::lim_Ts)
      .def_prop_rw("passes", [](const SMPCCore &c) { return c.stack.passes; },
                   [](SMPCCore &c, int v) { c.stack.passes = v; })
      .def_prop_rw("kkt_tol", [](const SMPCCore &c) { return c.stack.kkt_tol; },
                   [](SMPCCore &c, double v) { c.stack.kkt_tol = v; })
      .def_prop_rw("infeasible_margin",
                   [](const SMPCCore &c) { return c.stack.infeasible_margin; },
                   [](SMPCCore &c, double v) { c.stack.infeasible_margin = v; })
      .def_rw("null_space", &SMPCCore::null_space)
      .def_rw("ismc", &SMPCCore::ismc)
      .def_rw("use_wrench", &SMPCCore::use_wrench)
      .def_rw("switching", &SMPCCore::switching)
      .def_rw("sw_K", &SMPCCore::sw_K)
      .def_rw("sw_delta", &SMPCCore::sw_delta)
      .def_rw("sw_k1", &SMPCCore::sw_k1)
      .def_rw("sw_k2", &SMPCCore::sw_k2)
      .def_rw("sta_delta", &SMPCCore::sta_delta)
      .def_rw("sta_Ts", &SMPCCore::sta_Ts)
      .def_rw("friction_comp", &SMPCCore::friction_comp)
      .def_rw("fc", &SMPCCore::fc)
      .def_rw("n_scale", &SMPCCore::n_scale)
      .def_rw("P3", &SMPCCore::P3)
      .def_rw("Q3", &SMPCCore::Q3)
      .def_rw("R3", &SMPCCore::R3)
      .def_rw("T3", &SMPCCore::T3)
      .def_rw("l3", &SMPCCore::l3)
      .def_rw("qddd_max", &SMPCCore::qddd_max)
      .def_rw("jerk_step_scale", &SMPCCore::jerk_step_scale)
      .def("step3", &SMPCCore::step3,
           "OpSpaceSMPC3._step compiled (the torques through the channel, required): as "
           "step, with qdd_out the predicted acceleration.")
      .def("step", &SMPCCore::step,
           "OpSpaceSMPC._step compiled: (code, active bounds) when it answered (code 1: "
           "step 1; 2: step 2, the impedance gave way; 3: step 2, it held), (0, 0) when the "
           "Python step must (nothing changed).");
}
