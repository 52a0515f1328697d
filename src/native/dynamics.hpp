// The arm's dynamics for the compiled parts: a fixed-base chain of 1-DOF joints, rebuilt
// joint by joint from the Python model's data (opspace.core.native.dynamics_arguments) as a
// Pinocchio model, so Pinocchio's algorithms run on the model the Python side loaded from its
// URDF. This header is Pinocchio-free: the model lives in dynamics.cpp, the only translation
// unit that compiles Pinocchio's templates (over the 1-DOF joints alone), so the others
// build against Eigen only.
#pragma once

#include <Eigen/Dense>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

namespace opspace_native {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using VecRef = Eigen::Ref<const Vec>;

/// The Z-Y-X Euler angles (roll, pitch, yaw) [rad] of a rotation, R = Rz(yaw) Ry(pitch)
/// Rx(roll) (opspace.core.rotations.euler_zyx calls it).
inline Eigen::Vector3d euler_zyx(const Eigen::Matrix3d &Rr) {
  const double pitch = std::atan2(-Rr(2, 0), std::hypot(Rr(0, 0), Rr(1, 0)));
  return Eigen::Vector3d(std::atan2(Rr(2, 1), Rr(2, 2)), pitch, std::atan2(Rr(1, 0), Rr(0, 0)));
}

/// The version of Pinocchio the module was built against (its headers' PINOCCHIO_VERSION).
const char *pinocchio_version();

/// Pinocchio model and data of the arm (held in dynamics.cpp); n = nq = nv. A copy owns its
/// own model and data.
class Dynamics {
 public:
  Dynamics(const std::vector<int> &parents, const std::vector<std::string> &kinds,
           const std::vector<Eigen::Vector3d> &axes,
           const std::vector<Eigen::Matrix3d> &rotations,
           const std::vector<Eigen::Vector3d> &translations, const std::vector<double> &masses,
           const std::vector<Eigen::Vector3d> &levers,
           const std::vector<Eigen::Matrix3d> &inertias, const Eigen::Vector3d &gravity,
           const Vec &armature);
  Dynamics(const Dynamics &other);
  Dynamics(Dynamics &&other) noexcept;
  Dynamics &operator=(const Dynamics &other);
  Dynamics &operator=(Dynamics &&other) noexcept;
  ~Dynamics();

  int n = 0;
  int frame = -1;  // the end-effector frame (set_frame), -1: none

  /// Forward dynamics qdd = B^-1 (tau - C qd - g) [rad/s^2], (n,) (a reference to the
  /// data's ddq, valid until the next call).
  const Vec &aba(const VecRef &q, const VecRef &v, const VecRef &tau);

  /// Joint-space inertia B(q), both triangles filled [kg m^2], into ``M`` (n, n).
  void mass_matrix_into(const VecRef &q, Mat &M);
  Mat mass_matrix(const Vec &q);

  /// Inverse dynamics tau = B qdd + C qd + g [N m], (n,) (a reference to the data's tau,
  /// valid until the next call).
  const Vec &rnea(const VecRef &q, const VecRef &v, const VecRef &a);

  /// The belief's inverse dynamics B a + n_scale N [N m], (n,) (a reference, as rnea's):
  /// rnea(q, v, a) - (1 - n_scale) N(q, v). Every controller's torque is this function.
  const Vec &inverse_dynamics(const VecRef &q, const VecRef &v, const VecRef &a,
                              double n_scale);

  /// The nonlinear effects N = C qd + g [N m], (n,) (a reference, as rnea's).
  const Vec &nonlinear_effects(const VecRef &q, const VecRef &v);

  /// The gravity torque g(q) [N m], (n,) (a reference, as rnea's).
  const Vec &gravity(const VecRef &q);

  /// The belief's forward dynamics B^-1 (tau - n_scale N) [rad/s^2], (n,): aba with
  /// (1 - n_scale) N added to the torque.
  Vec forward_dynamics(const VecRef &q, const VecRef &v, const VecRef &tau, double n_scale);

  /// d/dt [B(q) a + n_scale N(q, v)] at constant a along q' = v, v' = a [N m/s], (n,), from
  /// the analytic RNEA derivatives: dRNEA/dq v + dRNEA/dv a - (1 - n_scale) [the same at
  /// a = 0] (that bracket is Nd).
  Vec dynamics_rate(const VecRef &q, const VecRef &v, const VecRef &a, double n_scale);

  /// The partial derivatives of rnea(q, v, a) by q, v and a, (n, n) each, added into the
  /// caller's (zeroed) matrices (Pinocchio's computeRNEADerivatives).
  void rnea_derivatives(const VecRef &q, const VecRef &v, const VecRef &a, Mat &dq, Mat &dv,
                        Mat &da);

  /// The end-effector frame: fixed to ``parent_joint`` (1-based, as in the Python model)
  /// at ``rotation``, ``translation`` in that joint's frame. Returns its frame index.
  int set_frame(int parent_joint, const Eigen::Matrix3d &rotation,
                const Eigen::Vector3d &translation);

  /// RobotModel.kinematics' library pass: the frame's position [m] and rotation, its
  /// Jacobian (6, n) [linear; angular] and classical acceleration Jd qd (6,), both
  /// LOCAL_WORLD_ALIGNED, into the caller's arrays.
  void kinematics(const VecRef &q, const VecRef &v, Eigen::Ref<Eigen::Vector3d> p,
                  Eigen::Ref<RowMat3> R, Eigen::Ref<RowMat> J,
                  Eigen::Ref<Eigen::Matrix<double, 6, 1>> Jd_qd);

  /// RobotModel.kinematics whole: the library pass (kinematics above), then the Z-Y-X Euler
  /// angles of ``Rref^T R`` and their maps, in the formulas of opspace.core.rotations:
  /// theta (3,), E (3, 3) with omega = E theta', JA = E^-1 Rref^T J_omega (3, n) and
  /// JdA qd = E^-1 Rref^T (Jd qd)_omega - E^-1 Ed theta' (3,).
  void task_kinematics(const VecRef &q, const VecRef &v, const Eigen::Ref<const RowMat3> &Rref,
                       Eigen::Ref<Eigen::Vector3d> p, Eigen::Ref<RowMat3> R,
                       Eigen::Ref<Eigen::Vector3d> theta, Eigen::Ref<RowMat> J,
                       Eigen::Ref<Eigen::Matrix<double, 6, 1>> Jd_qd, Eigen::Ref<RowMat> JA,
                       Eigen::Ref<Eigen::Vector3d> JdA_qd, Eigen::Ref<RowMat3> E);

  /// The frame's placement alone (RobotModel.pose and .position).
  void placement(const VecRef &q, Eigen::Ref<Eigen::Vector3d> p, Eigen::Ref<RowMat3> R);

  /// RobotModel.pose: the frame's position [m] and the Z-Y-X Euler angles [rad] of
  /// ``Rref^T R`` (opspace.core.rotations.euler_zyx) into ``x`` (6,).
  void pose(const VecRef &q, const Eigen::Ref<const RowMat3> &Rref,
            Eigen::Ref<Eigen::Matrix<double, 6, 1>> x);

 private:
  struct Model;  // Pinocchio's model, data and a Jacobian workspace (dynamics.cpp)
  std::unique_ptr<Model> m_;
  void check_frame(const VecRef &q) const;
};

}  // namespace opspace_native
