#pragma once
/// RODAS4 steps, the stiff half of the auto integrator (adaptive.cpp). Internal to core/sim;
/// a template on the state count, so header-only, included by adaptive.cpp alone.

#include <Eigen/Dense>
#include <cstddef>

#include "core/sim/dynamics.hpp"
#include "core/sim/state_count.hpp"

namespace epsqc::sim {

// RODAS4 (Hairer & Wanner, Solving ODEs II, §IV.7) is in the form and with the coefficients of
// Boost.Odeint's rosenbrock4 (boost/numeric/odeint/stepper/rosenbrock4.hpp), except d4: odeint
// has +0.0362, Hairer's RODAS -0.0362; with odeint's sign, non-autonomous problems (the chirp)
// lose an order and needed 14x more steps here. Written on Eigen fixed-size types instead of
// calling odeint's uBLAS version, so that the stepping loop does no heap allocation, uses
// Eigen's LU, and can exploit q' = v (the reduced system below).
//
// Its workspace is allocated at construction (fixed capacity: no heap); Step() allocates
// nothing.
template <int N>
class Rodas4 {
 public:
  using Vec = StateVector<N>;

  explicit Rodas4(int n)
      : m_(n - 4),
        J_(n, n),
        S_(m_, m_),
        lu_(m_),
        u_R_(m_),
        r_R_(m_),
        dfdt_(n),
        fs_(n),
        xs_(n),
        rhs_(n),
        g1_(n),
        g2_(n),
        g3_(n),
        g4_(n),
        g5_(n),
        cont3_(n),
        cont4_(n) {}

  // J = df/dx and df/dt at (t, x): once for the attempts of a step from there.
  void Linearize(Dynamics& dyn, double t, std::size_t segment, const Vec& x) {
    dyn.Jacobian(t, segment, x.data(), J_.data());
    dyn.TimeDerivative(t, segment, x.data(), dfdt_.data());
  }

  // One step of size h from (t, x) with f0 = f(t, x) and the J and df/dt of Linearize: the new
  // state x_new and its error estimate err.
  void Step(Dynamics& dyn, std::size_t segment, double t, double h, const Vec& x, const Vec& f0,
            Vec& x_new, Vec& err) {
    // Stages g_k = (I/(gamma h) - J)^-1 (...), by the reduced system above.
    sigma_ = 1.0 / (gamma * h);
    S_ = -J_RR();
    S_.diagonal().array() += sigma_;
    S_.template leftCols<4>() -= (1.0 / sigma_) * J_Rq();
    lu_.compute(S_);
    rhs_ = f0 + (h * d1) * dfdt_;
    Solve(rhs_, g1_);
    xs_ = x + a21 * g1_;
    dyn.Derivatives(t + c2 * h, segment, xs_.data(), fs_.data());
    rhs_ = fs_ + (h * d2) * dfdt_ + (c21 / h) * g1_;
    Solve(rhs_, g2_);
    xs_ = x + a31 * g1_ + a32 * g2_;
    dyn.Derivatives(t + c3 * h, segment, xs_.data(), fs_.data());
    rhs_ = fs_ + (h * d3) * dfdt_ + (1.0 / h) * (c31 * g1_ + c32 * g2_);
    Solve(rhs_, g3_);
    xs_ = x + a41 * g1_ + a42 * g2_ + a43 * g3_;
    dyn.Derivatives(t + c4 * h, segment, xs_.data(), fs_.data());
    rhs_ = fs_ + (h * d4) * dfdt_ + (1.0 / h) * (c41 * g1_ + c42 * g2_ + c43 * g3_);
    Solve(rhs_, g4_);
    xs_ = x + a51 * g1_ + a52 * g2_ + a53 * g3_ + a54 * g4_;
    dyn.Derivatives(t + h, segment, xs_.data(), fs_.data());
    rhs_ = fs_ + (1.0 / h) * (c51 * g1_ + c52 * g2_ + c53 * g3_ + c54 * g4_);
    Solve(rhs_, g5_);
    xs_ += g5_;
    dyn.Derivatives(t + h, segment, xs_.data(), fs_.data());
    rhs_ = fs_ + (1.0 / h) * (c61 * g1_ + c62 * g2_ + c63 * g3_ + c64 * g4_ + c65 * g5_);
    Solve(rhs_, err);
    x_new = xs_ + err;
  }

  // After an accepted step: the coefficients of its continuous output.
  void PrepareDense() {
    cont3_ = d21 * g1_ + d22 * g2_ + d23 * g3_ + d24 * g4_ + d25 * g5_;
    cont4_ = d31 * g1_ + d32 * g2_ + d33 * g3_ + d34 * g4_ + d35 * g5_;
  }

  // The continuous output at t + s h (0 <= s < 1) of the accepted step from x to x_new.
  void DenseState(double s, const Vec& x, const Vec& x_new, Vec& xq) const {
    const double s1 = 1.0 - s;
    xq = x * s1 + s * (x_new + s1 * (cont3_ + s * cont4_));
  }

 private:
  static constexpr int kCap = kStateCapacity<N>;
  static constexpr int M = N == Eigen::Dynamic ? Eigen::Dynamic : N - 4;
  static constexpr int kCapM = N == Eigen::Dynamic ? kMaxStates : N - 4;
  using VecM = Eigen::Matrix<double, M, 1, 0, kCapM, 1>;
  using MatN = Eigen::Matrix<double, N, N, 0, kCap, kCap>;
  using MatM = Eigen::Matrix<double, M, M, 0, kCapM, kCapM>;

  // Coefficients (odeint default_rosenbrock_coefficients).
  static constexpr double gamma = 0.25, d1 = 0.25, d2 = -0.1043, d3 = 0.1035,
                          d4 = -0.3620000000000023e-01, c2 = 0.386, c3 = 0.21, c4 = 0.63;
  static constexpr double c21 = -0.5668800000000000e+01, a21 = 0.1544000000000000e+01,
                          c31 = -0.2430093356833875e+01, c32 = -0.2063599157091915e+00,
                          a31 = 0.9466785280815826e+00, a32 = 0.2557011698983284e+00,
                          c41 = -0.1073529058151375e+00, c42 = -0.9594562251023355e+01,
                          c43 = -0.2047028614809616e+02, a41 = 0.3314825187068521e+01,
                          a42 = 0.2896124015972201e+01, a43 = 0.9986419139977817e+00,
                          c51 = 0.7496443313967647e+01, c52 = -0.1024680431464352e+02,
                          c53 = -0.3399990352819905e+02, c54 = 0.1170890893206160e+02,
                          a51 = 0.1221224509226641e+01, a52 = 0.6019134481288629e+01,
                          a53 = 0.1253708332932087e+02, a54 = -0.6878860361058950e+00,
                          c61 = 0.8083246795921522e+01, c62 = -0.7981132988064893e+01,
                          c63 = -0.3152159432874371e+02, c64 = 0.1631930543123136e+02,
                          c65 = -0.6058818238834054e+01;
  static constexpr double d21 = 0.1012623508344586e+02, d22 = -0.7487995877610167e+01,
                          d23 = -0.3480091861555747e+02, d24 = -0.7992771707568823e+01,
                          d25 = 0.1025137723295662e+01, d31 = -0.6762803392801253e+00,
                          d32 = 0.6087714651680015e+01, d33 = 0.1643084320892478e+02,
                          d34 = 0.2476722511418386e+02, d35 = -0.6594389125716872e+01;

  // The stage equations (I/(gamma h) - J) u = r have the rows q' = v exactly (J_qq = 0,
  // J_qv = I): u_q = (r_q + u_v)/sigma with sigma = 1/(gamma h). Eliminating u_q leaves the
  // (n-4) x (n-4) system S u_R = r_R + J_Rq r_q / sigma over R = (velocities, effect states),
  // S = sigma I - J_RR - J_Rq P / sigma (P picks the velocities out of R).
  // Blocks of compile-time size where N is fixed.
  template <class V>
  decltype(auto) Rest(V& v) const {
    if constexpr (N == Eigen::Dynamic) {
      return v.tail(m_);
    } else {
      return v.template tail<M>();
    }
  }
  decltype(auto) J_Rq() {
    if constexpr (N == Eigen::Dynamic) {
      return J_.bottomLeftCorner(m_, 4);
    } else {
      return J_.template bottomLeftCorner<M, 4>();
    }
  }
  decltype(auto) J_RR() {
    if constexpr (N == Eigen::Dynamic) {
      return J_.bottomRightCorner(m_, m_);
    } else {
      return J_.template bottomRightCorner<M, M>();
    }
  }
  // u = (I/(gamma h) - J)^-1 r by the reduced system, with S factorised in lu_.
  void Solve(const Vec& r, Vec& u) {
    r_R_ = Rest(r) + (1.0 / sigma_) * (J_Rq() * r.template head<4>());
    u_R_ = lu_.solve(r_R_);
    Rest(u) = u_R_;
    u.template head<4>() = (r.template head<4>() + u_R_.template head<4>()) / sigma_;
  }

  int m_;  // reduced size n - 4
  MatN J_;
  MatM S_;
  Eigen::PartialPivLU<MatM> lu_;
  VecM u_R_, r_R_;
  double sigma_ = 0.0;
  Vec dfdt_, fs_, xs_, rhs_, g1_, g2_, g3_, g4_, g5_, cont3_, cont4_;
};

}  // namespace epsqc::sim
