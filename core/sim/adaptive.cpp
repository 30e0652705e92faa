#include "core/sim/adaptive.hpp"

#include <algorithm>
#include <boost/numeric/odeint.hpp>
#include <boost/numeric/odeint/external/eigen/eigen.hpp>
#include <cmath>
#include <limits>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/sim/rodas4.hpp"
#include "core/sim/state_count.hpp"

namespace epsqc::sim {
namespace {

// Stiffness switching, in the manner of LSODA: explicit steps while the stiffest effect
// state (LuGre: rate |v|/g ~ 1e5 |v| 1/s) leaves the step inside Dormand-Prince's stability
// region (~3.3 on the negative real axis), RODAS4 steps when it would not; the hysteresis
// between 1 and 2.5 avoids thrashing. On the paper's chirp the pinion mostly creeps
// (|v| < 1 cm/s) and ~85% of the steps are explicit, each ~4x cheaper than a RODAS4 step
// (no Jacobian, LU or solves); on the pulse the bristles are stiff for 0.5 s and RODAS4 takes
// steps several times longer than an explicit method could.
class StiffnessSwitch {
 public:
  // Whether the next step, of size h from a state whose stiffest effect rate is `rate` [1/s],
  // is a RODAS4 step.
  bool Rosenbrock(double rate, double h) {
    if (!rosenbrock_ && rate * h > kToRosenbrock) rosenbrock_ = true;
    if (rosenbrock_ && rate * h < kToExplicit) rosenbrock_ = false;
    return rosenbrock_;
  }

 private:
  static constexpr double kToRosenbrock = 2.5, kToExplicit = 1.0;
  bool rosenbrock_ = false;
};

// Error norm (RMS over the n states) relative to atol + rtol * |x| (the larger |x| of the
// step's two ends); infinite if x_new is not finite.
template <class Vec>
double ErrorNorm(const Vec& err, const Vec& x, const Vec& x_new, const Vec& atol, double rtol,
                 int n) {
  double sum = 0.0;
  bool finite = true;
  for (int j = 0; j < n; ++j) {
    const double sc = atol[j] + rtol * std::max(std::abs(x[j]), std::abs(x_new[j]));
    const double e = err[j] / sc;
    finite &= std::isfinite(x_new[j]);
    sum += e * e;
  }
  return finite ? std::sqrt(sum / n) : std::numeric_limits<double>::infinity();
}

// Step size control of Hairer & Wanner: h_new = h / fac with fac = err^(1/(p+1)) / 0.9
// limited to [1/6, 5], and Gustafsson's predictive correction from the previous accepted step
// (fewer rejections on smooth stretches). `exponent` is 1/(p+1).
class StepSizeControl {
 public:
  // The next step after accepting a step h with error norm `norm` (<= 1), `rejected` if an
  // attempt of this step was rejected before.
  double Accepted(double h, double norm, double exponent, bool rejected) {
    double fac = std::clamp(std::pow(norm, exponent) / 0.9, 1.0 / 6.0, 5.0);
    if (h_accepted_ > 0) {
      const double gus = std::clamp(
          h_accepted_ / h * std::pow(norm * norm / err_accepted_, exponent) / 0.9, 1.0 / 6.0, 5.0);
      fac = std::max(fac, gus);
    }
    h_accepted_ = h;
    err_accepted_ = std::max(1e-2, norm);
    double h_next = h / fac;
    if (rejected) h_next = std::min(h_next, h);  // no growth right after a rejection
    return h_next;
  }

  // The next attempt after rejecting a step h with error norm `norm` (> 1, or not finite).
  static double Rejected(double h, double norm, double exponent) {
    return h / (std::isfinite(norm) ? std::clamp(std::pow(norm, exponent) / 0.9, 1.0, 5.0) : 10.0);
  }

 private:
  double h_accepted_ = 0.0, err_accepted_ = 1.0;  // previous accepted step, for the controller
};

// The step size collapsed to h at t: throws NumericalError.
template <class Vec>
[[noreturn]] void ThrowStepCollapse(const Model& model, double t, double h, const Vec& err,
                                    const Vec& atol, int n) {
  // Name the state with the largest error: that is where the trouble is.
  int worst = 0;
  for (int j = 1; j < n; ++j) {
    if (!(std::abs(err[j]) / atol[j] <= std::abs(err[worst]) / atol[worst])) worst = j;
  }
  throw NumericalError(t, model.StateName(worst),
                       "simulation failed at t = " + FormatNumber(t, 6) +
                           " s: step size collapsed below " + FormatNumber(h, 6) + " s (state " +
                           model.StateName(worst) + ")");
}

// The auto integrator: Dormand-Prince 5(4) and RODAS4 (rodas4.hpp) steps with stiffness
// switching (StiffnessSwitch above).
template <int N>
void RunAutoSized(RunContext& run) {
  using Vec = StateVector<N>;
  Dynamics& dyn = run.dynamics;
  const Excitation& exc = dyn.excitation();
  const std::vector<double>& queries = run.queries;
  SimulationStats& stats = run.stats;
  const int n = dyn.size();
  const double tol = run.options.tolerance;
  const double max_step = run.options.max_step;
  if (!(tol > 0) || !(tol < 1)) {
    throw InputError("", "--tolerance", "must be in (0, 1), got " + FormatNumber(tol, 6));
  }
  // `tol` is the explicit method's local tolerance. RODAS4's error estimate is of order 3 and
  // its global error at a given local tolerance is ~30x smaller on the paper's tests, so it
  // runs at 30 tol for the same accuracy (calibrated on tests/core/sim/reference_test.cpp).
  const Vec atol_explicit = tol * Vec::Map(dyn.state_scale().data(), n);
  const Vec atol_rosenbrock = 30.0 * atol_explicit;
  const double t_end = queries.empty() ? 0.0 : queries.back();

  Vec x = Vec::Zero(n), x_new(n), f0(n), f_new(n), err(n), xq(n);
  Rodas4<N> rodas4(n);

  // The explicit partner: Dormand-Prince 5(4) from Boost.Odeint, first-same-as-last, with its
  // continuous output.
  namespace odeint = boost::numeric::odeint;
  using Dopri5 = odeint::runge_kutta_dopri5<Vec, double, Vec, double, odeint::vector_space_algebra>;
  Dopri5 dopri5;
  std::size_t segment = 0;
  auto system = [&](const Vec& xi, Vec& dxdt, double ti) {
    dyn.Derivatives(ti, segment, xi.data(), dxdt.data());
  };

  StiffnessSwitch stiffness;
  StepSizeControl control;

  std::size_t q = 0;
  while (q < queries.size() && queries[q] <= 0.0) run.Record(q++, 0.0, x.data());
  // Continuous output on (t, t_new] of the accepted step of size h from (t, x) to x_new.
  auto record_step = [&](bool rosenbrock, double t, double h, double t_new) {
    while (q < queries.size() && queries[q] <= t_new + 1e-12 * t_new) {
      const double s = std::min(1.0, (queries[q] - t) / h);
      if (s >= 1.0) {
        xq = x_new;
      } else if (rosenbrock) {
        rodas4.DenseState(s, x, x_new, xq);
      } else {
        dopri5.calc_state(t + s * h, xq, x, f0, t, x_new, f_new, t + h);
      }
      run.Record(q, queries[q], xq.data());
      ++q;
    }
  };

  // Segment boundaries: 0, the breakpoints inside (0, t_end), t_end.
  const std::vector<double>& bp = exc.breakpoints();
  std::size_t next_bp = 0;
  while (next_bp < bp.size() && bp[next_bp] <= 0.0) ++next_bp;

  double t = 0.0;
  double h = std::min(1e-5, max_step);
  double rate = 0.0;
  while (t < t_end) {
    const double seg_end = (next_bp < bp.size() && bp[next_bp] < t_end) ? bp[next_bp] : t_end;
    segment = exc.SegmentAt(0.5 * (t + seg_end));
    bool f0_valid = false;    // f(t, x) on this segment
    bool rate_valid = false;  // stiffest effect rate at (t, x)
    while (t < seg_end) {
      if (stats.steps + stats.rejected_steps >= run.next_check) {  // every 64 attempted steps
        run.CheckDeadline(t);
        run.next_check = stats.steps + stats.rejected_steps + 64;
      }
      const double span = seg_end - t;
      h = std::min(h, max_step);
      // Land exactly on the segment end rather than leave a sliver.
      if (h >= span * (1 - 1e-12) || span - h < 0.1 * h) h = span;
      if (!f0_valid) dyn.Derivatives(t, segment, x.data(), f0.data());
      if (!rate_valid) rate = dyn.CheckStep(t, segment, x.data(), 0.0, true);
      const bool rosenbrock = stiffness.Rosenbrock(rate, h);
      if (rosenbrock) {
        rodas4.Linearize(dyn, t, segment, x);
        ++stats.jacobians;
      }
      // Attempts from (t, x), smaller after each rejection, until one is accepted.
      bool rejected = false;
      for (;;) {
        const bool last = (h == span);  // re-evaluated: a rejected step is no longer the last
        if (rosenbrock) {
          rodas4.Step(dyn, segment, t, h, x, f0, x_new, err);
        } else {
          dopri5.do_step(system, x, f0, t, x_new, f_new, h, err);
        }
        // Error norm (RMS over states) relative to tol * (scale + |x|).
        const double norm = ErrorNorm(err, x, x_new, rosenbrock ? atol_rosenbrock : atol_explicit,
                                      rosenbrock ? 30.0 * tol : tol, n);
        // Local error ~ h^(p+1) of the embedded (lower) order p: 3 for RODAS4, 4 for DOPRI5.
        const double exponent = rosenbrock ? 0.25 : 0.2;
        if (norm <= 1.0) {
          rate = dyn.CheckStep(t + h, segment, x_new.data(), 0.0, true);
          rate_valid = true;
          const double t_new = last ? seg_end : t + h;
          if (rosenbrock) rodas4.PrepareDense();
          record_step(rosenbrock, t, h, t_new);
          t = t_new;
          x = x_new;
          if (rosenbrock) {
            f0_valid = false;
          } else {
            f0 = f_new;  // first same as last
            f0_valid = true;
          }
          ++stats.steps;
          h = control.Accepted(h, norm, exponent, rejected);
          break;
        }
        ++stats.rejected_steps;
        rejected = true;
        h = StepSizeControl::Rejected(h, norm, exponent);
        if (h < 1e-14 * std::max(1.0, t))
          ThrowStepCollapse(dyn.model(), t, h, err, atol_explicit, n);
      }
    }
    ++next_bp;
  }
}

}  // namespace

void RunAuto(RunContext& run) {
  WithStateCount(run.dynamics.size(),
                 [&run](auto size) { RunAutoSized<decltype(size)::value>(run); });
}

}  // namespace epsqc::sim
