// The six switching functions of sliding-mode control (docs/equations.md §5), one law for
// every compiled controller: sgn, saturation, sigmoid, the super-twisting algorithm and its
// smoothed form, or none. opspace.control.switching names them (SWITCHING_NAMES, in this
// enum's order) and holds their parameters.
#pragma once

#include "plant_core.hpp"

#include <algorithm>
#include <cmath>

namespace opspace_native {

enum Switching { SW_NONE = 0, SW_SIGN, SW_SATURATION, SW_SIGMOID, SW_STA, SW_SMOOTH_STA };

/// v_smc (n,) for the sliding variable ``sigma`` (n,): ``-K f(sigma)`` for the first-order
/// laws; for the super-twisting ``-k1 sqrt|s| f(s) + w``, with ``w`` advanced by the nominal
/// ``Ts`` and the previous step's advance corrected to the measured ``dt`` (``fprev``: its
/// f, used where ``has_fprev``). ``w`` and ``fprev`` are advanced in place.
inline void switching_law(int code, const Vec &K, const Vec &delta, const Vec &k1,
                          const Vec &k2, double sta_delta, double Ts, const Vec &sigma,
                          double dt, Eigen::Ref<Vec> w, Eigen::Ref<Vec> fprev, bool has_fprev,
                          Vec &v_smc) {
  const Eigen::Index n = sigma.size();
  v_smc.resize(n);
  switch (code) {
    case SW_NONE: v_smc.setZero(); break;
    case SW_SIGN:
      for (Eigen::Index i = 0; i < n; ++i) v_smc[i] = -K[i] * np_sign(sigma[i]);
      break;
    case SW_SATURATION:
      for (Eigen::Index i = 0; i < n; ++i)
        v_smc[i] = -K[i] * std::min(std::max(sigma[i] / delta[i], -1.0), 1.0);
      break;
    case SW_SIGMOID:
      for (Eigen::Index i = 0; i < n; ++i)
        v_smc[i] = -K[i] * sigma[i] / (delta[i] + std::abs(sigma[i]));
      break;
    default: {  // super-twisting, smoothed or not
      if (has_fprev && dt != Ts) w = Vec(w) - (dt - Ts) * k2.cwiseProduct(Vec(fprev));
      Vec f(n);
      for (Eigen::Index i = 0; i < n; ++i)
        f[i] = code == SW_SMOOTH_STA ? sigma[i] / (sta_delta + std::abs(sigma[i]))
                                     : np_sign(sigma[i]);
      for (Eigen::Index i = 0; i < n; ++i)
        v_smc[i] = -k1[i] * std::sqrt(std::abs(sigma[i])) * f[i] + w[i];
      w = Vec(w) - Ts * k2.cwiseProduct(f);
      fprev = f;
    }
  }
}

}  // namespace opspace_native
