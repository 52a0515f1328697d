// Bindings of the task stack's closed forms (stack_core.hpp): their own translation unit,
// so that a change here does not recompile Pinocchio's templates.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/pair.h>

#include "stack_core.hpp"

#include <initializer_list>
#include <stdexcept>
#include <string>

namespace nb = nanobind;
using namespace opspace_native;

using IVec = Eigen::Matrix<int, Eigen::Dynamic, 1>;

namespace {

/// A StackCore for n unknowns with the Python stack's pass limit and tolerances, after
/// checking the caller's output arrays (``where``: the function, for the message).
StackCore configured(const char *where, int n, int passes, double kkt_tol,
                     double infeasible_margin, const Eigen::Ref<SVec> &v_out,
                     const Eigen::Ref<IVec> &active_out) {
  if (v_out.size() != n || active_out.size() < n)
    throw std::invalid_argument(std::string(where) + ": v_out (n,) and active_out (>= n,)");
  StackCore core;
  core.n = n;
  core.passes = passes;
  core.kkt_tol = kkt_tol;
  core.infeasible_margin = infeasible_margin;
  return core;
}

/// The answer into the caller's arrays: v where solved, the active bounds; returns
/// (status, number of active bounds).
std::pair<int, int> answered(int status, const SVec &v, const std::vector<int> &active,
                             Eigen::Ref<SVec> v_out, Eigen::Ref<IVec> active_out) {
  if (status == STEP1_SOLVED) v_out = v;
  for (std::size_t j = 0; j < active.size(); ++j) active_out[j] = active[j];
  return {status, static_cast<int>(active.size())};
}

}  // namespace

/// The joint-limit kernels' argument check: every array (n,), n the first's length.
static void same_length(const char *name, std::initializer_list<Eigen::Index> sizes) {
  for (const Eigen::Index k : sizes)
    if (k != *sizes.begin())
      throw std::invalid_argument(std::string(name) + ": every array (n,)");
}

void bind_stack(nb::module_ &m) {
  m.def("step_one",
        [](const SMat &A_low, const SVec &b_low, const SVec &w_low, const SMat &E,
           const SVec &e, const SVec &lb, const SVec &ub, int passes, double kkt_tol,
           double infeasible_margin, Eigen::Ref<SVec> v_out, Eigen::Ref<IVec> active_out) {
          StackCore core = configured("step_one", static_cast<int>(E.cols()), passes, kkt_tol,
                                      infeasible_margin, v_out, active_out);
          const bool has_cost = A_low.rows() > 0, has_bounds = lb.size() > 0;
          if (has_cost && (A_low.cols() != core.n || b_low.size() != A_low.rows() ||
                           w_low.size() != A_low.rows()))
            throw std::invalid_argument("step_one: A_low (r, n), b_low (r,), w_low (r,)");
          if (has_bounds && (lb.size() != core.n || ub.size() != core.n))
            throw std::invalid_argument("step_one: lb, ub (n,) or both empty");
          SMat H;
          SVec g, v;
          if (has_cost) StackCore::lower_cost(A_low, b_low, w_low, H, g);
          std::vector<int> active;
          const int status = core.equality_optimum(has_cost ? &H : nullptr,
                                                   has_cost ? &g : nullptr, E, e,
                                                   has_bounds ? &lb : nullptr,
                                                   has_bounds ? &ub : nullptr, v, active);
          return answered(status, v, active, v_out, active_out);
        },
        nb::arg("A_low"), nb::arg("b_low"), nb::arg("w_low"), nb::arg("E"), nb::arg("e"),
        nb::arg("lb"), nb::arg("ub"), nb::arg("passes"), nb::arg("kkt_tol"),
        nb::arg("infeasible_margin"), nb::arg("v_out"), nb::arg("active_out"),
        "TaskStack step 1 in closed form (the lower rows' cost, then _equality_optimum): "
        "(status 0 QP / 1 solved / 2 infeasible, number of active bounds); v into v_out, the "
        "active bounds as +-(joint + 1) (+ upper) into active_out. Empty A_low: no lower "
        "level; empty lb, ub: no bounds.");
  m.def("step_two",
        [](const SMat &F, const SVec &f, const SMat &E, const SVec &e, const SVec &lb,
           const SVec &ub, int passes, double kkt_tol, double infeasible_margin,
           Eigen::Ref<SVec> v_out, Eigen::Ref<IVec> active_out) {
          StackCore core = configured("step_two", static_cast<int>(F.cols()), passes, kkt_tol,
                                      infeasible_margin, v_out, active_out);
          if (f.size() != F.rows() || (E.rows() > 0 && E.cols() != core.n) ||
              e.size() != E.rows())
            throw std::invalid_argument("step_two: F (p, n), f (p,), E (k, n), e (k,)");
          const bool has_bounds = lb.size() > 0;
          if (has_bounds && (lb.size() != core.n || ub.size() != core.n))
            throw std::invalid_argument("step_two: lb, ub (n,) or both empty");
          SVec v;
          std::vector<int> active;
          const SMat E_ = E.rows() > 0 ? E : SMat(0, core.n);
          const int status = core.weighted_optimum(F, f, E_, e, has_bounds ? &lb : nullptr,
                                                   has_bounds ? &ub : nullptr, v, active);
          return answered(status, v, active, v_out, active_out);
        },
        nb::arg("F"), nb::arg("f"), nb::arg("E"), nb::arg("e"), nb::arg("lb"), nb::arg("ub"),
        nb::arg("passes"), nb::arg("kkt_tol"), nb::arg("infeasible_margin"), nb::arg("v_out"),
        nb::arg("active_out"),
        "TaskStack._step_two: the weighted problem min 1/2 ||F v - f||^2, E v = e, bounds, "
        "by the dual active-set method, then solved on its active set from F's rows "
        "(StackCore::weighted_optimum): (status 0 QP / 1 solved, number of active bounds); E "
        "may have no rows; empty lb, ub: no bounds.");
  m.def("lower_cost", [](const SMat &A, const SVec &b, const SVec &w) {
          SMat H;
          SVec g;
          StackCore::lower_cost(A, b, w, H, g);
          return std::make_pair(H, g);
        }, nb::arg("A"), nb::arg("b"), nb::arg("w"),
        "TaskStack._lower_cost on stacked rows: (H, g) normalised by max diag H.");
  m.def("joint_limit_bounds",
        [](const SVec &q_min, const SVec &q_max, const SVec &qd_max, const SVec &qdd_max,
           double Ts, const SVec &q, const SVec &qd, Eigen::Ref<SVec> lb_out,
           Eigen::Ref<SVec> ub_out) {
          same_length("joint_limit_bounds", {q.size(), qd.size(), q_min.size(), q_max.size(),
                                             qd_max.size(), qdd_max.size(), lb_out.size(),
                                             ub_out.size()});
          SVec lb, ub;
          joint_limit_bounds(q_min, q_max, qd_max, qdd_max, Ts, q, qd, lb, ub);
          lb_out = lb;
          ub_out = ub;
        },
        nb::arg("q_min"), nb::arg("q_max"), nb::arg("qd_max"), nb::arg("qdd_max"),
        nb::arg("Ts"), nb::arg("q"), nb::arg("qd"), nb::arg("lb_out"), nb::arg("ub_out"),
        "JointLimits.bounds: (lb, ub) on qdd into lb_out, ub_out.");
  m.def("joint_limit_jerk_bounds",
        [](const SVec &q_min, const SVec &q_max, const SVec &qd_max, const SVec &qdd_max,
           const SVec &qddd_max, double Ts, const SVec &q, const SVec &qd, const SVec &qdd,
           Eigen::Ref<SVec> lb_out, Eigen::Ref<SVec> ub_out) {
          same_length("joint_limit_jerk_bounds",
                      {q.size(), qd.size(), qdd.size(), q_min.size(), q_max.size(),
                       qd_max.size(), qdd_max.size(), qddd_max.size(), lb_out.size(),
                       ub_out.size()});
          SVec lb, ub;
          joint_limit_jerk_bounds(q_min, q_max, qd_max, qdd_max, qddd_max, Ts, q, qd, qdd, lb,
                                  ub);
          lb_out = lb;
          ub_out = ub;
        },
        nb::arg("q_min"), nb::arg("q_max"), nb::arg("qd_max"), nb::arg("qdd_max"),
        nb::arg("qddd_max"), nb::arg("Ts"), nb::arg("q"), nb::arg("qd"), nb::arg("qdd"),
        nb::arg("lb_out"), nb::arg("ub_out"),
        "JointLimits.jerk_bounds: (lb, ub) on the jerk into lb_out, ub_out.");
  m.def("joint_limit_acceleration_targets",
        [](const SVec &q_min, const SVec &q_max, const SVec &qd_max, const SVec &qdd_max,
           double Ts, const SVec &q, const SVec &qd, Eigen::Ref<SVec> lb_out,
           Eigen::Ref<SVec> ub_out) {
          same_length("joint_limit_acceleration_targets",
                      {q.size(), qd.size(), q_min.size(), q_max.size(), qd_max.size(),
                       qdd_max.size(), lb_out.size(), ub_out.size()});
          SVec lb, ub;
          joint_limit_acceleration_targets(q_min, q_max, qd_max, qdd_max, Ts, q, qd, lb, ub);
          lb_out = lb;
          ub_out = ub;
        },
        nb::arg("q_min"), nb::arg("q_max"), nb::arg("qd_max"), nb::arg("qdd_max"),
        nb::arg("Ts"), nb::arg("q"), nb::arg("qd"), nb::arg("lb_out"), nb::arg("ub_out"),
        "JointLimits.acceleration_targets: (lb2, ub2) on qdd(k+1) into lb_out, ub_out.");
}
