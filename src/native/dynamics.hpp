// A fixed-base chain of 1-DOF joints as a Pinocchio model, rebuilt joint by joint from the
// Python model's data (opspace.native.dynamics_arguments): the same joint types, placements,
// inertias, armature and gravity, so Pinocchio's C++ algorithms (header-only templates, no
// library linked) run on the model the Python side loaded from its URDF.
#pragma once

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <stdexcept>
#include <string>
#include <vector>

namespace opspace_native {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;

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

/// Pinocchio model and data of the arm; n = nq = nv.
struct Dynamics {
  pinocchio::Model model;
  pinocchio::Data data;
  int n = 0;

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

  /// Inverse dynamics tau = B qdd + C qd + g [N m], (n,).
  Vec rnea(const Vec &q, const Vec &v, const Vec &a) {
    return pinocchio::rnea(model, data, q, v, a);
  }
};

}  // namespace opspace_native
