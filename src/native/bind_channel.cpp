// Bindings of the filtered channel's step (channel_core.hpp), in their own translation unit.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>

#include "channel_core.hpp"

namespace nb = nanobind;
using namespace opspace_native;

void bind_channel(nb::module_ &m) {
  nb::class_<ChannelCore>(m, "ChannelCore")
      .def(nb::init<Dynamics &>(), nb::arg("dynamics"), nb::keep_alive<1, 2>(),
           "A channel step on the belief's compiled twin (shared, kept alive).")
      .def_rw("n_scale", &ChannelCore::n_scale)
      .def_rw("friction", &ChannelCore::friction)
      .def_rw("friction_rate", &ChannelCore::friction_rate)
      .def_rw("fr", &ChannelCore::fr)
      .def_rw("inv_alpha_v", &ChannelCore::inv_alpha_v)
      .def_rw("beta_v", &ChannelCore::beta_v)
      .def_rw("alpha", &ChannelCore::alpha)
      .def_rw("beta", &ChannelCore::beta)
      .def_rw("Ts", &ChannelCore::Ts)
      .def_rw("one_minus_a", &ChannelCore::one_minus_a)
      .def_rw("b", &ChannelCore::b)
      .def_rw("discrete", &ChannelCore::discrete)
      .def_rw("difference", &ChannelCore::difference)
      .def_rw("k2", &ChannelCore::k2)
      .def_rw("d", &ChannelCore::d)
      .def_rw("Ad", &ChannelCore::Ad)
      .def_rw("Bd", &ChannelCore::Bd)
      .def_rw("C", &ChannelCore::C)
      .def_rw("D", &ChannelCore::D)
      .def("acceleration", &ChannelCore::acceleration, nb::arg("q"), nb::arg("qd"),
           nb::arg("x3"), "FeedbackLinearization.acceleration [rad/s^2] (n,).")
      .def("rate_terms", &ChannelCore::rate_terms, nb::arg("q"), nb::arg("qd"),
           nb::arg("qdd"), "FeedbackLinearization.rate_terms, analytic [N m/s] (n,).")
      .def("step", &ChannelCore::step, nb::arg("q"), nb::arg("qd"), nb::arg("meas_q"),
           nb::arg("meas_qd"), nb::arg("dt"), nb::arg("ext"), nb::arg("a"),
           nb::arg("first"), nb::arg("x"), nb::arg("line"), nb::arg("u_last"),
           nb::arg("qd_prev"), nb::arg("tau_out"), nb::arg("qdd_out"), nb::arg("x3_out"),
           "FilteredTorqueChannel.step: the command into tau_out (qdd, x3 it used into "
           "qdd_out, x3_out); advances the state arrays in place.");
}
