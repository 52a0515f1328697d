// Binding of the switching law (switching_core.hpp): the one the Python switching functions
// (opspace.control.switching) call and the compiled controllers evaluate inside their steps.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>

#include "switching_core.hpp"

namespace nb = nanobind;
using namespace opspace_native;

void bind_switching(nb::module_ &m) {
  m.def("switching_law",
        [](int code, const Vec &K, const Vec &delta, const Vec &k1, const Vec &k2,
           double sta_delta, double Ts, const Vec &sigma, double dt, Eigen::Ref<Vec> w,
           Eigen::Ref<Vec> fprev, bool has_fprev) {
          Vec v_smc;
          switching_law(code, K, delta, k1, k2, sta_delta, Ts, sigma, dt, w, fprev, has_fprev,
                        v_smc);
          return v_smc;
        },
        nb::arg("code"), nb::arg("K"), nb::arg("delta"), nb::arg("k1"), nb::arg("k2"),
        nb::arg("sta_delta"), nb::arg("Ts"), nb::arg("sigma"), nb::arg("dt"),
        nb::arg("w").noconvert(), nb::arg("fprev").noconvert(), nb::arg("has_fprev"),
        "v_smc (n,) of the switching law ``code`` (0 none, 1 sign, 2 saturation, 3 sigmoid, "
        "4 super-twisting, 5 smoothed super-twisting) at sigma (n,); the super-twisting's "
        "integral w (n,) and last f(s) fprev (n,) are advanced in place.");
}
