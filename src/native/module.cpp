// opspace._native: the compiled parts of opspace (nanobind), each held and called by the
// Python object it serves (opspace.core.native builds the model's twin). The tests compare
// them with independent references (Pinocchio's Python algorithms, closed forms, the
// readable references in tests/), and the plant's period and the op-space SMPC's step with
// their Python twins.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "plant_core.hpp"

namespace nb = nanobind;
using namespace opspace_native;

void bind_stack(nb::module_ &m);    // bind_stack.cpp
void bind_channel(nb::module_ &m);  // bind_channel.cpp
void bind_smpc(nb::module_ &m);     // bind_smpc.cpp
void bind_loop(nb::module_ &m);     // bind_loop.cpp
void bind_joint_smc(nb::module_ &m);  // bind_joint_smc.cpp
void bind_switching(nb::module_ &m);  // bind_switching.cpp
void bind_friction(nb::module_ &m);   // bind_friction.cpp

NB_MODULE(_native, m) {
  m.doc() = "Compiled parts of opspace: the arm's kinematics and dynamics over Pinocchio's "
            "C++ templates, the friction law, the filtered channel, the control steps, the "
            "plant's control period and the simulation loop.";
  m.attr("PINOCCHIO_VERSION") = pinocchio_version();
  bind_stack(m);
  bind_channel(m);
  bind_smpc(m);
  bind_loop(m);
  bind_joint_smc(m);
  bind_switching(m);
  bind_friction(m);

  nb::class_<Dynamics>(m, "Dynamics")
      .def(nb::init<const std::vector<int> &, const std::vector<std::string> &,
                    const std::vector<Eigen::Vector3d> &, const std::vector<Eigen::Matrix3d> &,
                    const std::vector<Eigen::Vector3d> &, const std::vector<double> &,
                    const std::vector<Eigen::Vector3d> &, const std::vector<Eigen::Matrix3d> &,
                    const Eigen::Vector3d &, const Vec &>(),
           nb::arg("parents"), nb::arg("kinds"), nb::arg("axes"), nb::arg("rotations"),
           nb::arg("translations"), nb::arg("masses"), nb::arg("levers"), nb::arg("inertias"),
           nb::arg("gravity"), nb::arg("armature"))
      .def_ro("n", &Dynamics::n)
      .def("aba", [](Dynamics &d, const Vec &q, const Vec &v, const Vec &tau) -> Vec {
             return d.aba(q, v, tau);
           }, nb::arg("q"), nb::arg("v"), nb::arg("tau"), "Forward dynamics qdd [rad/s^2] (n,).")
      .def("mass_matrix", &Dynamics::mass_matrix, nb::arg("q"),
           "B(q) [kg m^2] (n, n), symmetric.")
      .def("rnea", [](Dynamics &d, const Vec &q, const Vec &v, const Vec &a) -> Vec {
             return d.rnea(q, v, a);
           }, nb::arg("q"), nb::arg("v"), nb::arg("a"), "Inverse dynamics tau [N m] (n,).")
      .def("inverse_dynamics",
           [](Dynamics &d, const Vec &q, const Vec &v, const Vec &a, double n_scale) -> Vec {
             return d.inverse_dynamics(q, v, a, n_scale);
           }, nb::arg("q"), nb::arg("v"), nb::arg("a"), nb::arg("n_scale"),
           "The belief's inverse dynamics B a + n_scale N [N m] (n,).")
      .def("nonlinear_effects", [](Dynamics &d, const Vec &q, const Vec &v) -> Vec {
             return d.nonlinear_effects(q, v);
           }, nb::arg("q"), nb::arg("v"), "N = C qd + g [N m] (n,).")
      .def("gravity", [](Dynamics &d, const Vec &q) -> Vec { return d.gravity(q); },
           nb::arg("q"), "g(q) [N m] (n,).")
      .def("forward_dynamics", &Dynamics::forward_dynamics, nb::arg("q"), nb::arg("v"),
           nb::arg("tau"), nb::arg("n_scale"),
           "The belief's forward dynamics B^-1 (tau - n_scale N) [rad/s^2] (n,).")
      .def("dynamics_rate", &Dynamics::dynamics_rate, nb::arg("q"), nb::arg("v"),
           nb::arg("a"), nb::arg("n_scale"),
           "d/dt [B a + n_scale N] at constant a [N m/s] (n,).")
      .def("rnea_derivatives",
           [](Dynamics &d, const Vec &q, const Vec &v, const Vec &a) {
             Mat dq = Mat::Zero(d.n, d.n), dv = Mat::Zero(d.n, d.n), da = Mat::Zero(d.n, d.n);
             d.rnea_derivatives(q, v, a, dq, dv, da);
             da.triangularView<Eigen::StrictlyLower>() =
                 da.transpose().triangularView<Eigen::StrictlyLower>();
             return std::make_tuple(dq, dv, da);
           }, nb::arg("q"), nb::arg("v"), nb::arg("a"),
           "d tau/d q, d tau/d qd, d tau/d qdd of RNEA (n, n) each (the last: B, both "
           "triangles).")
      .def("set_frame", &Dynamics::set_frame, nb::arg("parent_joint"), nb::arg("rotation"),
           nb::arg("translation"), "Add the end-effector frame; returns its index.")
      .def_ro("frame", &Dynamics::frame)
      .def("kinematics", &Dynamics::kinematics, nb::arg("q"), nb::arg("qd"), nb::arg("p"),
           nb::arg("R"), nb::arg("J"), nb::arg("Jd_qd"),
           "The frame's p, R, J (6, n) and Jd qd (6,), LOCAL_WORLD_ALIGNED, into the arrays.")
      .def("task_kinematics", &Dynamics::task_kinematics, nb::arg("q"), nb::arg("qd"),
           nb::arg("R_ref"), nb::arg("p"), nb::arg("R"), nb::arg("theta"), nb::arg("J"),
           nb::arg("Jd_qd"), nb::arg("JA"), nb::arg("JdA_qd"), nb::arg("E"),
           "RobotModel.kinematics whole (the pass and the Euler maps) into the arrays.")
      .def("placement", &Dynamics::placement, nb::arg("q"), nb::arg("p"), nb::arg("R"),
           "The frame's p and R into the arrays.")
      .def("pose", &Dynamics::pose, nb::arg("q"), nb::arg("R_ref"), nb::arg("x"),
           "RobotModel.pose (position, Z-Y-X Euler angles of R_ref^T R) into x (6,).");

  m.def("euler_zyx", [](const Eigen::Matrix3d &R) -> Eigen::Vector3d { return euler_zyx(R); },
        nb::arg("R"), "The Z-Y-X Euler angles (roll, pitch, yaw) [rad] (3,) of a rotation (3, 3).");

  nb::class_<Tableau>(m, "Tableau")
      .def(nb::init<>())
      .def_rw("stages", &Tableau::stages)
      .def_rw("gamma", &Tableau::gamma)
      .def_rw("a", &Tableau::a)
      .def_rw("c", &Tableau::c)
      .def_rw("m", &Tableau::m)
      .def_rw("alpha", &Tableau::alpha);

  nb::class_<FilterChannel>(m, "FilterChannel")
      .def(nb::init<>())
      .def_rw("order", &FilterChannel::order)
      .def_rw("Ad", &FilterChannel::Ad)
      .def_rw("Bd", &FilterChannel::Bd)
      .def_rw("C", &FilterChannel::C)
      .def_rw("D", &FilterChannel::D)
      .def_rw("node_s", &FilterChannel::node_s)
      .def_rw("node_cA", &FilterChannel::node_cA)
      .def_rw("node_gB", &FilterChannel::node_gB);

  nb::class_<StopSurfaces>(m, "StopSurfaces")
      .def(nb::init<>())
      .def_rw("present", &StopSurfaces::present)
      .def_rw("lower", &StopSurfaces::lower)
      .def_rw("upper", &StopSurfaces::upper)
      .def_rw("zone", &StopSurfaces::zone)
      .def("near_any", &StopSurfaces::near_any, nb::arg("q"), nb::arg("qd"), nb::arg("T"));

  nb::class_<PlantCore>(m, "PlantCore")
      .def(nb::init<Dynamics, Tableau, Tableau, bool, Friction, FilterChannel, bool, Vec,
                    StopSurfaces>(),
           nb::arg("dynamics"), nb::arg("ros34"), nb::arg("ros2"), nb::arg("friction_on"),
           nb::arg("friction"), nb::arg("filter"), nb::arg("saturate"), nb::arg("effort_max"),
           nb::arg("stops"))
      .def("stops_near", [](const PlantCore &c, const Vec &q, const Vec &qd, double T) {
             return c.stops.near_any(q, qd, T);
           }, nb::arg("q"), nb::arg("qd"), nb::arg("T"),
           "EndStops.near(q, qd, T).any() on the stop surfaces it was given.")
      .def("advance", &PlantCore::advance, nb::arg("q"), nb::arg("qd"), nb::arg("u"),
           nb::arg("direct"), nb::arg("x"), nb::arg("q_out"), nb::arg("qd_out"),
           nb::arg("x_out"), nb::arg("tau_out"), nb::arg("saturated_out"), nb::arg("h"),
           nb::arg("substeps"),
           "One control period on the quiet path into the *_out arrays; returns the "
           "ROS34PW2 steps redone.");
}
