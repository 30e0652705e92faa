#pragma once
/// The integrators' compile-time state counts: the dispatch WithStateCount and the fixed-size
/// state vector of a count N. Internal to core/sim (rk4.cpp, adaptive.cpp).

#include <Eigen/Core>
#include <type_traits>

#include "core/model/model.hpp"

namespace epsqc::sim {

// Calls f(std::integral_constant<int, N>) with N = n for the common state counts, so the
// integrator kernels run on fixed-size Eigen types (the 9-state nominal model: unrolled 5x5 LU),
// and N = Eigen::Dynamic (fixed capacity kMaxStates) otherwise.
template <class F>
void WithStateCount(int n, F&& f) {
#ifdef EPSQC_SANITIZE_BUILD
  // The sanitizer build instantiates the nominal 9-state kernel and the dynamic one only: the
  // 8-, 10- and 11-state kernels are the same template code, and five instantiations under
  // ASan+UBSan are the longest compile of the whole suite.
  if (n == 9) return f(std::integral_constant<int, 9>{});
  return f(std::integral_constant<int, Eigen::Dynamic>{});
#else
  switch (n) {
    case 8:
      return f(std::integral_constant<int, 8>{});
    case 9:
      return f(std::integral_constant<int, 9>{});
    case 10:
      return f(std::integral_constant<int, 10>{});
    case 11:
      return f(std::integral_constant<int, 11>{});
    default:
      return f(std::integral_constant<int, Eigen::Dynamic>{});
  }
#endif
}

// Capacity of a kernel's state-sized types: N, or kMaxStates for N = Eigen::Dynamic.
template <int N>
inline constexpr int kStateCapacity = N == Eigen::Dynamic ? kMaxStates : N;

// A state of a kernel for N states: fixed-size, or dynamic with fixed capacity (no heap).
template <int N>
using StateVector = Eigen::Matrix<double, N, 1, 0, kStateCapacity<N>, 1>;

}  // namespace epsqc::sim
