#include "core/sim/rk4.hpp"

#include <algorithm>
#include <boost/numeric/odeint.hpp>
#include <boost/numeric/odeint/external/eigen/eigen.hpp>
#include <cmath>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/sim/state_count.hpp"

namespace epsqc::sim {
namespace {

template <int N>
void RunRk4Sized(RunContext& run) {
  namespace odeint = boost::numeric::odeint;
  using Vec = StateVector<N>;
  using Stepper = odeint::runge_kutta4<Vec, double, Vec, double, odeint::vector_space_algebra>;
  Dynamics& dyn = run.dynamics;
  const Excitation& exc = dyn.excitation();
  const std::vector<double>& queries = run.queries;
  const int n = dyn.size();
  const double h = run.options.step;
  if (!(h > 0) || !std::isfinite(h)) {
    throw InputError("", "--step",
                     "must be a positive number of seconds, got " + FormatNumber(h, 6));
  }
  const double t_end = queries.empty() ? 0.0 : queries.back();
  auto system = [&](const Vec& x, Vec& dxdt, double t) {
    dyn.Derivatives(t, exc.SegmentAt(t), x.data(), dxdt.data());
  };
  Stepper stepper;
  Vec x = Vec::Zero(n), x1(n), f0(n), f1(n), xq(n);
  system(x, f0, 0.0);
  std::size_t q = 0;
  while (q < queries.size() && queries[q] <= 0.0) run.Record(q++, 0.0, x.data());
  const long steps = static_cast<long>(std::ceil(t_end / h - 1e-9));
  for (long k = 0; k < steps; ++k) {
    if (k % 64 == 0) run.CheckDeadline(k * h);
    const double t0 = k * h;  // times from the step count: no drift
    const double t1 = std::min((k + 1) * h, t_end);
    const double hk = t1 - t0;
    stepper.do_step(system, x, f0, t0, x1, hk);
    // The effect checks (physical range, stability limit) run every 8 steps: the rate varies
    // smoothly over 0.8 ms and costs an exp(). A blow-up in between is caught at the next
    // check, or by the finite check that runs every step.
    if (k % 8 == 0) {
      dyn.CheckStep(t1, exc.SegmentAt(t1), x1.data(), h, false);
    } else {
      dyn.CheckFinite(t1, x1.data(), h);
    }
    system(x1, f1, t1);  // also the first stage of the next step
    while (q < queries.size() && queries[q] <= t1 + 1e-12 * t1) {
      const double s = (queries[q] - t0) / hk;
      if (s >= 1.0 - 1e-12) {
        run.Record(q, queries[q], x1.data());
      } else {
        // Cubic Hermite from the states and slopes at both ends.
        const double s2 = s * s, s3 = s2 * s;
        xq = (2 * s3 - 3 * s2 + 1) * x + ((s3 - 2 * s2 + s) * hk) * f0 + (-2 * s3 + 3 * s2) * x1 +
             ((s3 - s2) * hk) * f1;
        run.Record(q, queries[q], xq.data());
      }
      ++q;
    }
    x = x1;
    f0 = f1;
    ++run.stats.steps;
  }
}

}  // namespace

void RunRk4(RunContext& run) {
  WithStateCount(run.dynamics.size(),
                 [&run](auto size) { RunRk4Sized<decltype(size)::value>(run); });
}

}  // namespace epsqc::sim
