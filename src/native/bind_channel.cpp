// Bindings of the filtered channel's kernels (channel_core.hpp), in their own translation
// unit. Every array a call takes is checked against the model's n joints and the filter
// model's order here (the kernels index them unchecked).
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>

#include "channel_core.hpp"

#include <stdexcept>
#include <string>

namespace nb = nanobind;
using namespace opspace_native;

namespace {

void need(bool ok, const char *what) {
  if (!ok) throw std::invalid_argument(std::string("filtered channel: ") + what);
}

/// The filter model's state arrays for n joints: x (n, k), line (max(d, 1), n), u_last (n,).
void state_ok(const FilterModel &f, Eigen::Index n, const RowMat &x, const RowMat &line,
              const Vec &u_last) {
  need(x.rows() == n && x.cols() == f.Ad.rows() && f.Ad.cols() == f.Ad.rows() &&
           f.Bd.size() == f.Ad.rows() && f.C.size() == f.Ad.rows(),
       "x needs shape (n, the filter's order)");
  need(line.cols() == n && line.rows() >= std::max(f.d, 1), "line needs (max(d, 1), n)");
  need(u_last.size() == n, "u_last needs n values");
}

void joints_ok(const Linearization &l, std::initializer_list<Eigen::Index> sizes) {
  for (const Eigen::Index s : sizes)
    need(s == l.dyn->n, "every vector needs one value per joint");
  need(l.inv_alpha_v.size() == l.dyn->n && l.beta_v.size() == l.dyn->n &&
           (!l.friction || l.fr.n() == l.dyn->n),
       "the law's alpha, beta and friction need one value per joint");
}

}  // namespace

void bind_channel(nb::module_ &m) {
  nb::class_<FilterModel>(m, "FilterModel")
      .def(nb::init<>())
      .def_rw("d", &FilterModel::d)
      .def_rw("Ad", &FilterModel::Ad)
      .def_rw("Bd", &FilterModel::Bd)
      .def_rw("C", &FilterModel::C)
      .def_rw("D", &FilterModel::D)
      .def("predict_x3",
           [](const FilterModel &f, const RowMat &x, const RowMat &line, const Vec &u_last) {
             state_ok(f, u_last.size(), x, line, u_last);
             return f.predict_x3(x, line, u_last);
           },
           nb::arg("x"), nb::arg("line"), nb::arg("u_last"),
           "FilterEstimate.predict: x3 d steps ahead [N m] (n,).")
      .def("x3_now",
           [](const FilterModel &f, const RowMat &x, const RowMat &line, const Vec &u_last) {
             state_ok(f, u_last.size(), x, line, u_last);
             return f.x3_now(x, line, u_last);
           },
           nb::arg("x"), nb::arg("line"), nb::arg("u_last"), "FilterEstimate.x3_now [N m] (n,).")
      .def("push",
           [](const FilterModel &f, const Vec &tau, Eigen::Ref<RowMat> x,
              Eigen::Ref<RowMat> line, Eigen::Ref<Vec> u_last) {
             state_ok(f, tau.size(), x, line, u_last);
             f.push(tau, x, line, u_last);
           },
           nb::arg("tau"), nb::arg("x").noconvert(), nb::arg("line").noconvert(),
           nb::arg("u_last").noconvert(), "FilterEstimate.push: advances the arrays in place.");

  nb::class_<Linearization>(m, "Linearization")
      .def(nb::init<Dynamics &>(), nb::arg("dynamics"), nb::keep_alive<1, 2>(),
           "The law (5.14) on the belief's compiled twin (shared, kept alive).")
      .def_rw("n_scale", &Linearization::n_scale)
      .def_rw("friction", &Linearization::friction)
      .def_rw("friction_rate", &Linearization::friction_rate)
      .def_rw("fr", &Linearization::fr)
      .def_rw("inv_alpha_v", &Linearization::inv_alpha_v)
      .def_rw("beta_v", &Linearization::beta_v)
      .def("acceleration",
           [](Linearization &l, const Vec &q, const Vec &qd, const Vec &x3) {
             joints_ok(l, {q.size(), qd.size(), x3.size()});
             return l.acceleration(q, qd, x3);
           },
           nb::arg("q"), nb::arg("qd"), nb::arg("x3"),
           "FeedbackLinearization.acceleration [rad/s^2] (n,).")
      .def("rate_terms",
           [](Linearization &l, const Vec &q, const Vec &qd, const Vec &qdd) {
             joints_ok(l, {q.size(), qd.size(), qdd.size()});
             return l.rate_terms(q, qd, qdd);
           },
           nb::arg("q"), nb::arg("qd"), nb::arg("qdd"),
           "FeedbackLinearization.rate_terms, analytic [N m/s] (n,).")
      .def("torque_for_rate",
           [](Linearization &l, const Vec &q, const Vec &v, const Vec &rate, const Vec &x3) {
             joints_ok(l, {q.size(), v.size(), rate.size(), x3.size()});
             return l.torque_for_rate(q, v, rate, x3);
           },
           nb::arg("q"), nb::arg("v"), nb::arg("rate"), nb::arg("x3"),
           "(1/alpha) [B v + rate + beta x3] [N m] (n,).")
      .def("torque",
           [](Linearization &l, const Vec &q, const Vec &qd, const Vec &qdd, const Vec &x3,
              const Vec &v) {
             joints_ok(l, {q.size(), qd.size(), qdd.size(), x3.size(), v.size()});
             return l.torque(q, qd, qdd, x3, v);
           },
           nb::arg("q"), nb::arg("qd"), nb::arg("qdd"), nb::arg("x3"), nb::arg("v"),
           "FeedbackLinearization.torque, analytic [N m] (n,).");

  nb::class_<ChannelCore>(m, "ChannelCore")
      .def(nb::init<const Linearization &, const FilterModel &>(), nb::arg("linearization"),
           nb::arg("filter_model"), nb::keep_alive<1, 2>(),
           "The channel on copies of a linearisation and a filter model (the first, which "
           "holds the belief's twin, kept alive).")
      .def_ro("fl", &ChannelCore::fl)
      .def_ro("fm", &ChannelCore::fm)
      .def_prop_ro("n", [](const ChannelCore &c) { return c.fl.dyn->n; })
      .def_rw("alpha", &ChannelCore::alpha)
      .def_rw("beta", &ChannelCore::beta)
      .def_rw("Ts", &ChannelCore::Ts)
      .def_rw("one_minus_a", &ChannelCore::one_minus_a)
      .def_rw("b", &ChannelCore::b)
      .def_rw("discrete", &ChannelCore::discrete)
      .def_rw("difference", &ChannelCore::difference)
      .def_rw("k2", &ChannelCore::k2)
      .def("torque_for_jerk",
           [](ChannelCore &c, const Vec &q, const Vec &qd, const Vec &qdd, const Vec &x3,
              const Vec &v) {
             joints_ok(c.fl, {q.size(), qd.size(), qdd.size(), x3.size(), v.size()});
             return c.torque_for_jerk(q, qd, qdd, x3, v);
           },
           nb::arg("q"), nb::arg("qd"), nb::arg("qdd"), nb::arg("x3"), nb::arg("v"),
           "FilteredTorqueChannel.torque_for_jerk, analytic rate terms [N m] (n,).")
      .def("torque_for_rate",
           [](ChannelCore &c, const Vec &q, const Vec &v, const Vec &rate, const Vec &x3) {
             joints_ok(c.fl, {q.size(), v.size(), rate.size(), x3.size()});
             return c.torque_for_rate(q, v, rate, x3);
           },
           nb::arg("q"), nb::arg("v"), nb::arg("rate"), nb::arg("x3"),
           "FilteredTorqueChannel.torque_for_jerk with the rate terms given [N m] (n,).")
      .def("outer_jerk",
           [](const ChannelCore &c, const Vec &a, const Vec &qdd) {
             joints_ok(c.fl, {a.size(), qdd.size()});
             return c.outer_jerk(a, qdd);
           },
           nb::arg("a"), nb::arg("qdd"), "k2 (a - qdd) [rad/s^3] (n,).")
      .def("measured_acceleration",
           [](const ChannelCore &c, const Vec &meas_qd, double dt, bool first,
              Eigen::Ref<Vec> qd_prev) {
             joints_ok(c.fl, {meas_qd.size(), qd_prev.size()});
             return c.measured_acceleration(meas_qd, dt, first, qd_prev);
           },
           nb::arg("meas_qd"), nb::arg("dt"), nb::arg("first"), nb::arg("qd_prev").noconvert(),
           "The backward difference of the measured velocity; remembers meas_qd in qd_prev.")
      .def("state",
           [](ChannelCore &c, const Vec &q, const Vec &qd, const Vec &meas_q, const Vec &meas_qd,
              double dt, const Vec &ext, bool first, const RowMat &x, const RowMat &line,
              const Vec &u_last, Eigen::Ref<Vec> qd_prev, Eigen::Ref<Vec> qdd_out,
              Eigen::Ref<Vec> x3_out) {
             const Eigen::Index n = c.fl.dyn->n;
             joints_ok(c.fl, {q.size(), qd.size(), meas_q.size(), meas_qd.size(),
                              qd_prev.size(), qdd_out.size(), x3_out.size()});
             need(ext.size() == 0 || ext.size() == n, "ext needs n values or none");
             state_ok(c.fm, n, x, line, u_last);
             c.state(q, qd, meas_q, meas_qd, dt, ext, first, x, line, u_last, qd_prev, qdd_out,
                     x3_out);
           },
           nb::arg("q"), nb::arg("qd"), nb::arg("meas_q"), nb::arg("meas_qd"), nb::arg("dt"),
           nb::arg("ext"), nb::arg("first"), nb::arg("x"), nb::arg("line"), nb::arg("u_last"),
           nb::arg("qd_prev").noconvert(), nb::arg("qdd_out").noconvert(),
           nb::arg("x3_out").noconvert(), "FilteredTorqueChannel.state into qdd_out, x3_out.")
      .def("step",
           [](ChannelCore &c, const Vec &q, const Vec &qd, const Vec &meas_q, const Vec &meas_qd,
              double dt, const Vec &ext, const Vec &a, bool first, Eigen::Ref<RowMat> x,
              Eigen::Ref<RowMat> line, Eigen::Ref<Vec> u_last, Eigen::Ref<Vec> qd_prev,
              Eigen::Ref<Vec> tau_out, Eigen::Ref<Vec> qdd_out, Eigen::Ref<Vec> x3_out) {
             const Eigen::Index n = c.fl.dyn->n;
             joints_ok(c.fl, {q.size(), qd.size(), meas_q.size(), meas_qd.size(), a.size(),
                              qd_prev.size(), tau_out.size(), qdd_out.size(), x3_out.size()});
             need(ext.size() == 0 || ext.size() == n, "ext needs n values or none");
             state_ok(c.fm, n, x, line, u_last);
             c.step(q, qd, meas_q, meas_qd, dt, ext, a, first, x, line, u_last, qd_prev, tau_out,
                    qdd_out, x3_out);
           },
           nb::arg("q"), nb::arg("qd"), nb::arg("meas_q"), nb::arg("meas_qd"), nb::arg("dt"),
           nb::arg("ext"), nb::arg("a"), nb::arg("first"), nb::arg("x").noconvert(),
           nb::arg("line").noconvert(), nb::arg("u_last").noconvert(),
           nb::arg("qd_prev").noconvert(), nb::arg("tau_out").noconvert(),
           nb::arg("qdd_out").noconvert(), nb::arg("x3_out").noconvert(),
           "FilteredTorqueChannel.step: the command into tau_out (qdd, x3 it used into "
           "qdd_out, x3_out); advances the state arrays in place.");
}
