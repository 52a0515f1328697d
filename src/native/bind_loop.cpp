// Bindings of the simulation loop's compiled period (loop_core.hpp), in their own
// translation unit.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/tuple.h>

#include "loop_core.hpp"

namespace nb = nanobind;
using namespace opspace_native;

void bind_loop(nb::module_ &m) {
  m.def("run_periods", &run_periods,
        "simulate._loop's periods k0 .. k1 - 1 compiled (loop_core.hpp; opspace.sim.fused): "
        "(periods done, stop code, ROS34PW2 steps redone, the plant's step count, the "
        "controller's last stamp and interval). Stop codes: 0 all done, 1 the controller "
        "needs its Python step, 2 the plant is not quiet (neither period begun), 3 a "
        "non-finite torque, 4 a non-finite state (that period logged).");
  m.def("run_joint_smc_periods", &run_joint_smc_periods,
        "simulate._loop's periods k0 .. k1 - 1 compiled with the joint-space SMC's kernel "
        "(loop_core.hpp): run_periods' tuple and the delay line's index after.");
  m.def("run_joint_smc3_periods", &run_joint_smc3_periods,
        "run_joint_smc_periods with the kernel at order 3 (JointSMC3), the torque by the "
        "channel's kernels on the channel's state arrays in place.");
  m.attr("LOOP_FLAGS") = static_cast<int>(F_COUNT);
}
