// Bindings of the filtered channel's kernels (channel_core.hpp), in their own translation unit.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/pair.h>

#include "channel_core.hpp"

namespace nb = nanobind;
using namespace opspace_native;

void bind_channel(nb::module_ &m) {
  nb::class_<FilterModel>(m, "FilterModel")
      .def(nb::init<>())
      .def_rw("d", &FilterModel::d)
      .def_rw("Ad", &FilterModel::Ad)
      .def_rw("Bd", &FilterModel::Bd)
      .def_rw("C", &FilterModel::C)
      .def_rw("D", &FilterModel::D)
      .def("predict_x3", &FilterModel::predict_x3, nb::arg("x"), nb::arg("line"),
           nb::arg("u_last"), "FilterEstimate.predict: x3 d steps ahead [N m] (n,).")
      .def("x3_now", &FilterModel::x3_now, nb::arg("x"), nb::arg("line"), nb::arg("u_last"),
           "FilterEstimate.x3_now [N m] (n,).")
      .def("push", &FilterModel::push, nb::arg("tau"), nb::arg("x"), nb::arg("line"),
           nb::arg("u_last"), "FilterEstimate.push: advances the arrays in place.");

  nb::class_<Linearization>(m, "Linearization")
      .def(nb::init<Dynamics &>(), nb::arg("dynamics"), nb::keep_alive<1, 2>(),
           "The law (5.14) on the belief's compiled twin (shared, kept alive).")
      .def_rw("n_scale", &Linearization::n_scale)
      .def_rw("friction", &Linearization::friction)
      .def_rw("friction_rate", &Linearization::friction_rate)
      .def_rw("fr", &Linearization::fr)
      .def_rw("inv_alpha_v", &Linearization::inv_alpha_v)
      .def_rw("beta_v", &Linearization::beta_v)
      .def("acceleration", &Linearization::acceleration, nb::arg("q"), nb::arg("qd"),
           nb::arg("x3"), "FeedbackLinearization.acceleration [rad/s^2] (n,).")
      .def("rate_terms", &Linearization::rate_terms, nb::arg("q"), nb::arg("qd"),
           nb::arg("qdd"), "FeedbackLinearization.rate_terms, analytic [N m/s] (n,).")
      .def("torque_for_rate", &Linearization::torque_for_rate, nb::arg("q"), nb::arg("v"),
           nb::arg("rate"), nb::arg("x3"), "(1/alpha) [B v + rate + beta x3] [N m] (n,).")
      .def("torque", &Linearization::torque, nb::arg("q"), nb::arg("qd"), nb::arg("qdd"),
           nb::arg("x3"), nb::arg("v"), "FeedbackLinearization.torque, analytic [N m] (n,).");

  nb::class_<ChannelCore>(m, "ChannelCore")
      .def(nb::init<const Linearization &, const FilterModel &>(), nb::arg("linearization"),
           nb::arg("filter_model"), nb::keep_alive<1, 2>(),
           "The channel on copies of a linearisation and a filter model (the first, which "
           "holds the belief's twin, kept alive).")
      .def_ro("fl", &ChannelCore::fl)
      .def_ro("fm", &ChannelCore::fm)
      .def_rw("alpha", &ChannelCore::alpha)
      .def_rw("beta", &ChannelCore::beta)
      .def_rw("Ts", &ChannelCore::Ts)
      .def_rw("one_minus_a", &ChannelCore::one_minus_a)
      .def_rw("b", &ChannelCore::b)
      .def_rw("discrete", &ChannelCore::discrete)
      .def_rw("difference", &ChannelCore::difference)
      .def_rw("k2", &ChannelCore::k2)
      .def("torque_for_jerk", &ChannelCore::torque_for_jerk, nb::arg("q"), nb::arg("qd"),
           nb::arg("qdd"), nb::arg("x3"), nb::arg("v"),
           "FilteredTorqueChannel.torque_for_jerk, analytic rate terms [N m] (n,).")
      .def("torque_for_rate", &ChannelCore::torque_for_rate, nb::arg("q"), nb::arg("v"),
           nb::arg("rate"), nb::arg("x3"),
           "FilteredTorqueChannel.torque_for_jerk with the rate terms given [N m] (n,).")
      .def("measured_acceleration", &ChannelCore::measured_acceleration, nb::arg("meas_qd"),
           nb::arg("dt"), nb::arg("first"), nb::arg("qd_prev"),
           "The backward difference of the measured velocity; remembers meas_qd in qd_prev.")
      .def("state", &ChannelCore::state, nb::arg("q"), nb::arg("qd"), nb::arg("meas_q"),
           nb::arg("meas_qd"), nb::arg("dt"), nb::arg("ext"), nb::arg("first"), nb::arg("x"),
           nb::arg("line"), nb::arg("u_last"), nb::arg("qd_prev"), nb::arg("qdd_out"),
           nb::arg("x3_out"), "FilteredTorqueChannel.state into qdd_out, x3_out.")
      .def("step", &ChannelCore::step, nb::arg("q"), nb::arg("qd"), nb::arg("meas_q"),
           nb::arg("meas_qd"), nb::arg("dt"), nb::arg("ext"), nb::arg("a"),
           nb::arg("first"), nb::arg("x"), nb::arg("line"), nb::arg("u_last"),
           nb::arg("qd_prev"), nb::arg("tau_out"), nb::arg("qdd_out"), nb::arg("x3_out"),
           "FilteredTorqueChannel.step: the command into tau_out (qdd, x3 it used into "
           "qdd_out, x3_out); advances the state arrays in place.");
}
