// A fixed-base chain of 1-DOF joints as a Pinocchio model, rebuilt joint by joint from the
// Python model's data (opspace.core.native.dynamics_arguments): the same joint types, placements,
// inertias, armature and gravity, so Pinocchio's C++ algorithms (header-only templates, no
// library linked) run on the model the Python side loaded from its URDF.
#pragma once

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/frames.hpp>

#include <stdexcept>
#include <string>
#include <vector>

namespace opspace_native {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

inline pinocchio::JointModel joint_of(const std::string &kind, const Eigen::Vector3d &axis) {
  using namespace pinocchio;
  if (kind == "JointModelRX") return JointModelRX();
  if (kind == "JointModelRY") return JointModelRY();
  if (kind == "JointModelRZ") return JointModelRZ();
  if (kind == "JointModelRevoluteUnaligned") return JointModelRevoluteUnaligned(axis);
  if (kind == "JointModelPX") return JointModelPX();
  if (kind == "JointModelPY") return JointModelPY();
  if (kind == "JointModelPZ") return JointModelPZ();
  if (kind == "JointModelPrismaticUnaligned") return JointModelPrismaticUnaligned(axis);
  throw std::invalid_argument("joint kind " + kind + ": the native step takes 1-DOF revolute "
                              "or prismatic joints only");
}

/// The Z-Y-X Euler angles (roll, pitch, yaw) [rad] of a rotation (opspace.core.rotations.euler_zyx).
inline Eigen::Vector3d euler_zyx(const Eigen::Matrix3d &Rr) {
  const double pitch = std::atan2(-Rr(2, 0), std::hypot(Rr(0, 0), Rr(1, 0)));
  return Eigen::Vector3d(std::atan2(Rr(2, 1), Rr(2, 2)), pitch, std::atan2(Rr(1, 0), Rr(0, 0)));
}

/// Pinocchio model and data of the arm; n = nq = nv.
struct Dynamics {
  pinocchio::Model model;
  pinocchio::Data data;
  int n = 0;
  int frame = -1;  // the end-effector frame (set_frame), -1: none
  Mat Jw_;         // Jacobian workspace (6, n)

  void check_frame(const Eigen::Ref<const Vec> &q) const {
    if (frame < 0) throw std::invalid_argument("Dynamics: no frame set (set_frame)");
    if (q.size() != n) throw std::invalid_argument("Dynamics: q needs one entry per joint");
  }

  Dynamics(const std::vector<int> &parents, const std::vector<std::string> &kinds,
           const std::vector<Eigen::Vector3d> &axes,
           const std::vector<Eigen::Matrix3d> &rotations,
           const std::vector<Eigen::Vector3d> &translations, const std::vector<double> &masses,
           const std::vector<Eigen::Vector3d> &levers,
           const std::vector<Eigen::Matrix3d> &inertias, const Eigen::Vector3d &gravity,
           const Vec &armature) {
    const std::size_t nj = kinds.size();
    if (parents.size() != nj || axes.size() != nj || rotations.size() != nj ||
        translations.size() != nj || masses.size() != nj || levers.size() != nj ||
        inertias.size() != nj)
      throw std::invalid_argument("Dynamics: one entry per joint in every list");
    for (std::size_t i = 0; i < nj; ++i) {
      pinocchio::SE3 placement(rotations[i], translations[i]);
      auto id = model.addJoint(static_cast<pinocchio::JointIndex>(parents[i]),
                               joint_of(kinds[i], axes[i]), placement,
                               "joint" + std::to_string(i + 1));
      model.appendBodyToJoint(id, pinocchio::Inertia(masses[i], levers[i], inertias[i]),
                              pinocchio::SE3::Identity());
    }
    if (model.nq != model.nv || armature.size() != model.nv)
      throw std::invalid_argument("Dynamics: armature has one entry per joint");
    model.armature = armature;
    model.gravity.linear(gravity);
    data = pinocchio::Data(model);
    n = model.nv;
  }

  /// Forward dynamics qdd = B^-1 (tau - C qd - g) [rad/s^2], (n,) (a reference to the
  /// data's ddq, valid until the next call).
  template <typename V1, typename V2, typename V3>
  const Vec &aba(const Eigen::MatrixBase<V1> &q, const Eigen::MatrixBase<V2> &v,
                 const Eigen::MatrixBase<V3> &tau) {
    return pinocchio::aba(model, data, q, v, tau, pinocchio::Convention::WORLD);
  }

  /// Joint-space inertia B(q), both triangles filled [kg m^2], into ``M`` (n, n).
  void mass_matrix_into(const Vec &q, Mat &M) {
    pinocchio::crba(model, data, q, pinocchio::Convention::WORLD);
    M = data.M;
    M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
  }

  Mat mass_matrix(const Vec &q) {
    Mat M(n, n);
    mass_matrix_into(q, M);
    return M;
  }

  /// The end-effector frame: fixed to ``parent_joint`` (1-based, as in the Python model)
  /// at ``rotation``, ``translation`` in that joint's frame. Returns its frame index.
  int set_frame(int parent_joint, const Eigen::Matrix3d &rotation,
                const Eigen::Vector3d &translation) {
    if (parent_joint < 1 || parent_joint > static_cast<int>(model.njoints) - 1)
      throw std::invalid_argument("Dynamics.set_frame: parent joint out of range");
    const auto parent = static_cast<pinocchio::JointIndex>(parent_joint);
    pinocchio::Frame f("ee", parent, 0, pinocchio::SE3(rotation, translation),
                       pinocchio::OP_FRAME);
    frame = static_cast<int>(model.addFrame(f));
    data = pinocchio::Data(model);
    return frame;
  }

  /// RobotModel.kinematics' library pass: the frame's position [m] and rotation, its
  /// Jacobian (6, n) [linear; angular] and classical acceleration Jd qd (6,), both
  /// LOCAL_WORLD_ALIGNED, into the caller's arrays.
  void kinematics(const Eigen::Ref<const Vec> &q, const Eigen::Ref<const Vec> &v,
                  Eigen::Ref<Eigen::Vector3d> p, Eigen::Ref<RowMat3> R, Eigen::Ref<RowMat> J,
                  Eigen::Ref<Eigen::Matrix<double, 6, 1>> Jd_qd) {
    check_frame(q);
    if (v.size() != n || J.rows() != 6 || J.cols() != n)
      throw std::invalid_argument("Dynamics.kinematics: qd (n,) and J (6, n)");
    const auto f = static_cast<pinocchio::FrameIndex>(frame);
    pinocchio::forwardKinematics(model, data, q, v, Vec::Zero(n));
    pinocchio::computeJointJacobians(model, data);
    pinocchio::updateFramePlacement(model, data, f);
    Jw_.setZero(6, n);
    pinocchio::getFrameJacobian(model, data, f, pinocchio::LOCAL_WORLD_ALIGNED, Jw_);
    J = Jw_;
    const auto acc = pinocchio::getFrameClassicalAcceleration(model, data, f,
                                                              pinocchio::LOCAL_WORLD_ALIGNED);
    Jd_qd.head<3>() = acc.linear();
    Jd_qd.tail<3>() = acc.angular();
    p = data.oMf[f].translation();
    R = data.oMf[f].rotation();
  }

  /// RobotModel.kinematics whole: the library pass (kinematics above), then the Z-Y-X Euler
  /// angles of ``Rref^T R`` and their maps, in the formulas of opspace.core.rotations:
  /// theta (3,), E (3, 3) with omega = E theta', JA = E^-1 Rref^T J_omega (3, n) and
  /// JdA qd = E^-1 Rref^T (Jd qd)_omega - E^-1 Ed theta' (3,).
  void task_kinematics(const Eigen::Ref<const Vec> &q, const Eigen::Ref<const Vec> &v,
                       const Eigen::Ref<const RowMat3> &Rref, Eigen::Ref<Eigen::Vector3d> p,
                       Eigen::Ref<RowMat3> R, Eigen::Ref<Eigen::Vector3d> theta,
                       Eigen::Ref<RowMat> J, Eigen::Ref<Eigen::Matrix<double, 6, 1>> Jd_qd,
                       Eigen::Ref<RowMat> JA, Eigen::Ref<Eigen::Vector3d> JdA_qd,
                       Eigen::Ref<RowMat3> E) {
    if (JA.rows() != 3 || JA.cols() != n)
      throw std::invalid_argument("Dynamics.task_kinematics: JA (3, n)");
    kinematics(q, v, p, R, J, Jd_qd);
    theta = euler_zyx(Rref.transpose() * R);
    const double cp = std::cos(theta[1]), sp = std::sin(theta[1]);
    const double cy = std::cos(theta[2]), sy = std::sin(theta[2]);
    E << cy * cp, -sy, 0.0, sy * cp, cy, 0.0, -sp, 0.0, 1.0;
    Eigen::Matrix3d Einv;
    Einv << cy / cp, sy / cp, 0.0, -sy, cy, 0.0, cy * sp / cp, sy * sp / cp, 1.0;
    const Eigen::Matrix3d Einv_R = Einv * Rref.transpose();
    JA = Einv_R * J.bottomRows<3>();
    const Eigen::Vector3d td = JA * v;
    const double pd = td[1], yd = td[2];
    Eigen::Matrix3d Ed;
    Ed << -sy * cp * yd - cy * sp * pd, -cy * yd, 0.0, cy * cp * yd - sy * sp * pd, -sy * yd,
        0.0, -cp * pd, 0.0, 0.0;
    JdA_qd = Einv_R * Jd_qd.tail<3>() - Einv * (Ed * td);
  }

  /// The frame's placement alone (RobotModel.pose and .position).
  void placement(const Eigen::Ref<const Vec> &q, Eigen::Ref<Eigen::Vector3d> p,
                 Eigen::Ref<RowMat3> R) {
    check_frame(q);
    const auto f = static_cast<pinocchio::FrameIndex>(frame);
    pinocchio::framesForwardKinematics(model, data, q);
    p = data.oMf[f].translation();
    R = data.oMf[f].rotation();
  }

  /// RobotModel.pose: the frame's position [m] and the Z-Y-X Euler angles [rad] of
  /// ``Rref^T R`` (opspace.core.rotations.euler_zyx) into ``x`` (6,).
  void pose(const Eigen::Ref<const Vec> &q, const Eigen::Ref<const RowMat3> &Rref,
            Eigen::Ref<Eigen::Matrix<double, 6, 1>> x) {
    Eigen::Vector3d p;
    RowMat3 R;
    placement(q, p, R);
    x.head<3>() = p;
    x.tail<3>() = euler_zyx(Rref.transpose() * R);
  }

  /// Inverse dynamics tau = B qdd + C qd + g [N m], (n,).
  Vec rnea(const Vec &q, const Vec &v, const Vec &a) {
    return pinocchio::rnea(model, data, q, v, a);
  }
};

}  // namespace opspace_native
