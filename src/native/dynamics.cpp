// dynamics.hpp's Dynamics over Pinocchio: the only translation unit of opspace._native that
// compiles Pinocchio's templates. The model's joints are a collection of the 1-DOF joints
// the Python model can hand over (and the mimic joint Pinocchio's model code refers to), so
// the algorithms' joint visitors are instantiated over those alone rather than over all of
// Pinocchio's joint types: the same algorithms, the same arithmetic, a fraction of the build.
#include "dynamics.hpp"

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <stdexcept>

namespace opspace_native {

/// The joints a Dynamics model is built of (Pinocchio's JointCollectionDefaultTpl, cut down).
template <typename _Scalar, int _Options>
struct OneDofJoints {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;

  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options> JointModelRevoluteUnaligned;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 0> JointModelPX;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 1> JointModelPY;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 2> JointModelPZ;
  typedef pinocchio::JointModelPrismaticUnalignedTpl<Scalar, Options>
      JointModelPrismaticUnaligned;
  typedef pinocchio::JointModelMimicTpl<Scalar, Options, OneDofJoints> JointModelMimic;
  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ, JointModelRevoluteUnaligned,
                         JointModelPX, JointModelPY, JointModelPZ, JointModelPrismaticUnaligned,
                         boost::recursive_wrapper<JointModelMimic>>
      JointModelVariant;

  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
  typedef pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options> JointDataRevoluteUnaligned;
  typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 0> JointDataPX;
  typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 1> JointDataPY;
  typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 2> JointDataPZ;
  typedef pinocchio::JointDataPrismaticUnalignedTpl<Scalar, Options> JointDataPrismaticUnaligned;
  typedef pinocchio::JointDataMimicTpl<Scalar, Options, OneDofJoints> JointDataMimic;
  typedef boost::variant<JointDataRX, JointDataRY, JointDataRZ, JointDataRevoluteUnaligned,
                         JointDataPX, JointDataPY, JointDataPZ, JointDataPrismaticUnaligned,
                         boost::recursive_wrapper<JointDataMimic>>
      JointDataVariant;
};

using PinModel = pinocchio::ModelTpl<double, 0, OneDofJoints>;
using PinData = pinocchio::DataTpl<double, 0, OneDofJoints>;
using PinJoint = pinocchio::JointModelTpl<double, 0, OneDofJoints>;
using Joints = OneDofJoints<double, 0>;

const char *pinocchio_version() { return PINOCCHIO_VERSION; }

struct Dynamics::Model {
  PinModel model;
  PinData data;
  Mat Jw;  // Jacobian workspace (6, n)
  Vec tau;  // inverse_dynamics' result
};

static PinJoint joint_of(const std::string &kind, const Eigen::Vector3d &axis) {
  if (kind == "JointModelRX") return Joints::JointModelRX();
  if (kind == "JointModelRY") return Joints::JointModelRY();
  if (kind == "JointModelRZ") return Joints::JointModelRZ();
  if (kind == "JointModelRevoluteUnaligned") return Joints::JointModelRevoluteUnaligned(axis);
  if (kind == "JointModelPX") return Joints::JointModelPX();
  if (kind == "JointModelPY") return Joints::JointModelPY();
  if (kind == "JointModelPZ") return Joints::JointModelPZ();
  if (kind == "JointModelPrismaticUnaligned") return Joints::JointModelPrismaticUnaligned(axis);
  throw std::invalid_argument("joint kind " + kind + ": the native step takes 1-DOF revolute "
                              "or prismatic joints only");
}

Dynamics::Dynamics(const std::vector<int> &parents, const std::vector<std::string> &kinds,
                   const std::vector<Eigen::Vector3d> &axes,
                   const std::vector<Eigen::Matrix3d> &rotations,
                   const std::vector<Eigen::Vector3d> &translations,
                   const std::vector<double> &masses, const std::vector<Eigen::Vector3d> &levers,
                   const std::vector<Eigen::Matrix3d> &inertias, const Eigen::Vector3d &gravity,
                   const Vec &armature)
    : m_(std::make_unique<Model>()) {
  const std::size_t nj = kinds.size();
  if (parents.size() != nj || axes.size() != nj || rotations.size() != nj ||
      translations.size() != nj || masses.size() != nj || levers.size() != nj ||
      inertias.size() != nj)
    throw std::invalid_argument("Dynamics: one entry per joint in every list");
  PinModel &model = m_->model;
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
  m_->data = PinData(model);
  n = model.nv;
}

Dynamics::Dynamics(const Dynamics &other)
    : n(other.n), frame(other.frame), m_(std::make_unique<Model>(*other.m_)) {}
Dynamics::Dynamics(Dynamics &&other) noexcept = default;
Dynamics &Dynamics::operator=(const Dynamics &other) {
  if (this != &other) {
    n = other.n;
    frame = other.frame;
    m_ = std::make_unique<Model>(*other.m_);
  }
  return *this;
}
Dynamics &Dynamics::operator=(Dynamics &&other) noexcept = default;
Dynamics::~Dynamics() = default;

void Dynamics::check_frame(const VecRef &q) const {
  if (frame < 0) throw std::invalid_argument("Dynamics: no frame set (set_frame)");
  if (q.size() != n) throw std::invalid_argument("Dynamics: q needs one entry per joint");
}

const Vec &Dynamics::aba(const VecRef &q, const VecRef &v, const VecRef &tau) {
  return pinocchio::aba(m_->model, m_->data, q, v, tau, pinocchio::Convention::WORLD);
}

void Dynamics::mass_matrix_into(const VecRef &q, Mat &M) {
  pinocchio::crba(m_->model, m_->data, q, pinocchio::Convention::WORLD);
  M = m_->data.M;
  M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
}

Mat Dynamics::mass_matrix(const Vec &q) {
  Mat M(n, n);
  mass_matrix_into(q, M);
  return M;
}

const Vec &Dynamics::rnea(const VecRef &q, const VecRef &v, const VecRef &a) {
  return pinocchio::rnea(m_->model, m_->data, q, v, a);
}

const Vec &Dynamics::inverse_dynamics(const VecRef &q, const VecRef &v, const VecRef &a,
                                      double n_scale) {
  if (n_scale == 1.0) return rnea(q, v, a);
  m_->tau = rnea(q, v, a);
  m_->tau -= (1.0 - n_scale) * nonlinear_effects(q, v);
  return m_->tau;
}

const Vec &Dynamics::nonlinear_effects(const VecRef &q, const VecRef &v) {
  return pinocchio::nonLinearEffects(m_->model, m_->data, q, v);
}

const Vec &Dynamics::gravity(const VecRef &q) {
  return pinocchio::computeGeneralizedGravity(m_->model, m_->data, q);
}

Vec Dynamics::forward_dynamics(const VecRef &q, const VecRef &v, const VecRef &tau,
                               double n_scale) {
  if (n_scale == 1.0) return aba(q, v, tau);
  const Vec t = tau + (1.0 - n_scale) * nonlinear_effects(q, v);
  return aba(q, v, t);
}

Vec Dynamics::dynamics_rate(const VecRef &q, const VecRef &v, const VecRef &a, double n_scale) {
  Mat dq = Mat::Zero(n, n), dv = Mat::Zero(n, n), da = Mat::Zero(n, n);
  rnea_derivatives(q, v, a, dq, dv, da);
  Vec rate = dq * v + dv * a;
  if (n_scale != 1.0) {
    dq.setZero();
    dv.setZero();
    da.setZero();
    rnea_derivatives(q, v, Vec::Zero(n), dq, dv, da);
    rate -= (1.0 - n_scale) * (dq * v + dv * a);
  }
  return rate;
}

void Dynamics::rnea_derivatives(const VecRef &q, const VecRef &v, const VecRef &a, Mat &dq,
                                Mat &dv, Mat &da) {
  pinocchio::computeRNEADerivatives(m_->model, m_->data, q, v, a, dq, dv, da);
}

int Dynamics::set_frame(int parent_joint, const Eigen::Matrix3d &rotation,
                        const Eigen::Vector3d &translation) {
  PinModel &model = m_->model;
  if (parent_joint < 1 || parent_joint > static_cast<int>(model.njoints) - 1)
    throw std::invalid_argument("Dynamics.set_frame: parent joint out of range");
  const auto parent = static_cast<pinocchio::JointIndex>(parent_joint);
  pinocchio::FrameTpl<double, 0> f("ee", parent, 0, pinocchio::SE3(rotation, translation),
                                   pinocchio::OP_FRAME);
  frame = static_cast<int>(model.addFrame(f));
  m_->data = PinData(model);
  return frame;
}

void Dynamics::kinematics(const VecRef &q, const VecRef &v, Eigen::Ref<Eigen::Vector3d> p,
                          Eigen::Ref<RowMat3> R, Eigen::Ref<RowMat> J,
                          Eigen::Ref<Eigen::Matrix<double, 6, 1>> Jd_qd) {
  check_frame(q);
  if (v.size() != n || J.rows() != 6 || J.cols() != n)
    throw std::invalid_argument("Dynamics.kinematics: qd (n,) and J (6, n)");
  const PinModel &model = m_->model;
  PinData &data = m_->data;
  const auto f = static_cast<pinocchio::FrameIndex>(frame);
  pinocchio::forwardKinematics(model, data, q, v, Vec::Zero(n));
  pinocchio::computeJointJacobians(model, data);
  pinocchio::updateFramePlacement(model, data, f);
  m_->Jw.setZero(6, n);
  pinocchio::getFrameJacobian(model, data, f, pinocchio::LOCAL_WORLD_ALIGNED, m_->Jw);
  J = m_->Jw;
  const auto acc =
      pinocchio::getFrameClassicalAcceleration(model, data, f, pinocchio::LOCAL_WORLD_ALIGNED);
  Jd_qd.head<3>() = acc.linear();
  Jd_qd.tail<3>() = acc.angular();
  p = data.oMf[f].translation();
  R = data.oMf[f].rotation();
}

void Dynamics::task_kinematics(const VecRef &q, const VecRef &v,
                               const Eigen::Ref<const RowMat3> &Rref,
                               Eigen::Ref<Eigen::Vector3d> p, Eigen::Ref<RowMat3> R,
                               Eigen::Ref<Eigen::Vector3d> theta, Eigen::Ref<RowMat> J,
                               Eigen::Ref<Eigen::Matrix<double, 6, 1>> Jd_qd,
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
  Ed << -sy * cp * yd - cy * sp * pd, -cy * yd, 0.0, cy * cp * yd - sy * sp * pd, -sy * yd, 0.0,
      -cp * pd, 0.0, 0.0;
  JdA_qd = Einv_R * Jd_qd.tail<3>() - Einv * (Ed * td);
}

void Dynamics::placement(const VecRef &q, Eigen::Ref<Eigen::Vector3d> p, Eigen::Ref<RowMat3> R) {
  check_frame(q);
  const auto f = static_cast<pinocchio::FrameIndex>(frame);
  pinocchio::framesForwardKinematics(m_->model, m_->data, q);
  p = m_->data.oMf[f].translation();
  R = m_->data.oMf[f].rotation();
}

void Dynamics::pose(const VecRef &q, const Eigen::Ref<const RowMat3> &Rref,
                    Eigen::Ref<Eigen::Matrix<double, 6, 1>> x) {
  Eigen::Vector3d p;
  RowMat3 R;
  placement(q, p, R);
  x.head<3>() = p;
  x.tail<3>() = euler_zyx(Rref.transpose() * R);
}

}  // namespace opspace_native
