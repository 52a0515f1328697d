// Bindings of the joint friction kernel (friction_core.hpp), in their own translation unit.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>

#include "friction_core.hpp"

#include <stdexcept>
#include <string>

namespace nb = nanobind;
using namespace opspace_native;

namespace {

void same_joints(const Friction &f, Eigen::Index cols, const char *what) {
  if (cols != f.n())
    throw std::invalid_argument(std::string("friction: ") + what + " has " +
                                std::to_string(cols) + " joints, the model " +
                                std::to_string(f.n()));
}

}  // namespace

void bind_friction(nb::module_ &m) {
  nb::class_<Friction>(m, "Friction")
      .def(nb::init<>(), "No friction (zero joints): a placeholder where friction is off.")
      .def(nb::init<const Vec &, const Vec &, const Vec &, const Vec &, const Vec &,
                    const Vec &, const Vec &>(),
           nb::arg("tc"), nb::arg("ts"), nb::arg("a"), nb::arg("kv"), nb::arg("eta"),
           nb::arg("q0"), nb::arg("qd_th"),
           "Eq. (4.20) for n joints: tc, ts [N m], a [s/rad], kv [N m s/rad], eta [N m/rad], "
           "q0 [rad], qd_th [rad/s] > 0, each (n,).")
      .def_prop_ro("n", &Friction::n)
      .def_ro("band_slope", &Friction::band_slope,
              "Slope of the linear band |qd| < qd_th [N m s/rad] (n,).")
      .def("torque", [](const Friction &f, const Vec &q, const Vec &qd) {
             same_joints(f, q.size(), "q");
             same_joints(f, qd.size(), "qd");
             return f.torque(q, qd);
           }, nb::arg("q"), nb::arg("qd"), "The friction torque [N m] (n,) at one state.")
      .def("dtorque_dqd", [](const Friction &f, const Vec &qd) {
             same_joints(f, qd.size(), "qd");
             return f.dtorque_dqd(qd);
           }, nb::arg("qd"), "Diagonal of d tau_f / d qd [N m s/rad] (n,).")
      .def("rate", [](const Friction &f, const Vec &qd, const Vec &qdd) {
             same_joints(f, qd.size(), "qd");
             same_joints(f, qdd.size(), "qdd");
             return f.rate(qd, qdd);
           }, nb::arg("qd"), nb::arg("qdd"),
           "d tau_f / dt along q' = qd, qd' = qdd [N m/s] (n,).")
      .def("torque_rows", [](const Friction &f, const Eigen::Ref<const RowMat> &Q,
                             const Eigen::Ref<const RowMat> &QD) {
             same_joints(f, Q.cols(), "q");
             same_joints(f, QD.cols(), "qd");
             if (Q.rows() != QD.rows())
               throw std::invalid_argument("friction: q and qd need as many rows");
             return f.torque_rows(Q, QD);
           }, nb::arg("q"), nb::arg("qd"), "torque of every row (m, n) [N m].")
      .def("dtorque_rows", [](const Friction &f, const Eigen::Ref<const RowMat> &QD) {
             same_joints(f, QD.cols(), "qd");
             return f.dtorque_rows(QD);
           }, nb::arg("qd"), "dtorque_dqd of every row (m, n) [N m s/rad].");
}
