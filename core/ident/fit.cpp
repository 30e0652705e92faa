#include "core/ident/fit.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <numbers>
#include <thread>
#include <unsupported/Eigen/NonLinearOptimization>

#include "core/common/error.hpp"
#include "core/common/format.hpp"

namespace epsqc {

int ThreadCount(int requested) {
  return requested > 0 ? requested
                       : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

void ParallelFor(int n, int threads, const std::function<void(int)>& fn) {
  threads = std::clamp(threads, 1, std::max(1, n));
  if (threads == 1) {
    for (int k = 0; k < n; ++k) fn(k);
    return;
  }
  std::atomic<int> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto worker = [&] {
    for (int k = next++; k < n; k = next++) {
      try {
        fn(k);
      } catch (...) {
        std::lock_guard lock(error_mutex);
        if (!error) error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

ResidualFunction::ResidualFunction(const Evaluator& evaluator, std::map<std::string, double> noise)
    : evaluator_(evaluator), noise_(std::move(noise)) {
  for (const Measurement& m : evaluator_.runs()) {
    for (const std::string& c : ComparedChannels(m.trace)) {
      const auto it = noise_.find(c);
      if (it == noise_.end() || !(it->second > 0)) {
        throw InputError(m.source, c,
                         "the noise level of channel " + c +
                             " cannot be estimated (constant or too short a signal), so it "
                             "cannot be weighed in a fit");
      }
      size_ += m.trace.num_samples();
      const std::vector<double>& t = m.trace.channel("t");
      const double t_last = t.empty() || !(t.back() > 0) ? 1.0 : t.back();
      for (double ti : t) progress_.push_back(std::clamp(ti / t_last, 0.0, 1.0));
    }
  }
}

double ChiSquareWithin(const std::vector<double>& r, const std::vector<double>& progress,
                       double horizon) {
  double s = 0;
  for (std::size_t k = 0; k < r.size() && k < progress.size(); ++k) {
    if (progress[k] <= horizon) s += r[k] * r[k];
  }
  return s;
}

std::vector<Trace> ResidualFunction::Outputs(std::span<const double> params) const {
  return evaluator_.Simulate(params);
}

void ResidualFunction::Evaluate(std::span<const double> params, std::vector<double>& r) const {
  EvaluateWithin(params, 1.0, r);  // every progress value is <= 1: the whole runs
}

void ResidualFunction::EvaluateWithin(std::span<const double> params, double horizon,
                                      std::vector<double>& r) const {
  const std::vector<Trace> out = evaluator_.Simulate(params, horizon);
  r.assign(size_, 0.0);
  std::size_t k = 0;
  for (std::size_t run = 0; run < out.size(); ++run) {
    const Trace& measured = evaluator_.runs()[run].trace;
    for (const std::string& c : ComparedChannels(measured)) {
      const double inv_noise = 1.0 / noise_.at(c);
      const std::vector<double>& y = measured.channel(c);
      const std::vector<double>& ym = out[run].channel(c);
      for (std::size_t i = 0; i < y.size(); ++i, ++k) {
        if (i < ym.size() && progress_[k] <= horizon) r[k] = (y[i] - ym[i]) * inv_noise;
      }
    }
  }
}

double ChiSquare(const ResidualFunction& f, std::span<const double> params) {
  std::vector<double> r;
  f.Evaluate(params, r);
  double s = 0;
  for (double v : r) s += v * v;
  return s;
}

namespace {

// Internal coordinate u <-> parameter p for one free parameter (MINUIT's bound transforms).
struct Transform {
  enum Kind { kLinear, kLower, kUpper, kBoth, kPeriodic } kind = kLinear;
  double lo = 0, hi = 0, s = 1, p0 = 0;

  static Transform For(const ParamSpec& spec, double start, double scale) {
    Transform t;
    t.s = scale;
    t.p0 = start;
    t.lo = spec.lower;
    t.hi = spec.upper;
    const bool has_lo = std::isfinite(spec.lower), has_hi = std::isfinite(spec.upper);
    // An angle bounded by [-pi, pi] is periodic: let it run and wrap it.
    if (has_lo && has_hi && spec.lower == -std::numbers::pi && spec.upper == std::numbers::pi) {
      t.kind = kPeriodic;
      return t;
    }
    // Bounds far beyond the parameter's scale (1e12 N/m for a stiffness) are a sanity limit,
    // not a constraint the fit should feel: a one-sided map keeps u well scaled.
    const bool near_hi = has_hi && (spec.upper - start) < 1e3 * scale;
    const bool near_lo = has_lo && (start - spec.lower) < 1e3 * scale;
    if (near_lo && near_hi)
      t.kind = kBoth;
    else if (near_lo)
      t.kind = kLower;
    else if (near_hi)
      t.kind = kUpper;
    return t;
  }

  double ToParam(double u) const {
    switch (kind) {
      case kLinear:
        return p0 + s * u;
      case kPeriodic:
        return std::remainder(p0 + s * u, 2 * std::numbers::pi);
      case kLower:
        return lo + s * (std::sqrt(u * u + 1) - 1);
      case kUpper:
        return hi - s * (std::sqrt(u * u + 1) - 1);
      case kBoth:
        return lo + (hi - lo) * (std::sin(u) + 1) / 2;
    }
    return p0;
  }

  double ToInternal(double p) const {
    switch (kind) {
      case kLinear:
      case kPeriodic:
        return (p - p0) / s;
      case kLower: {
        const double a = (p - lo) / s + 1;
        return std::sqrt(std::max(0.0, a * a - 1));
      }
      case kUpper: {
        const double a = (hi - p) / s + 1;
        return std::sqrt(std::max(0.0, a * a - 1));
      }
      case kBoth:
        return std::asin(std::clamp(2 * (p - lo) / (hi - lo) - 1, -1.0, 1.0));
    }
    return 0;
  }
};

// Residual functor for Eigen's Levenberg-Marquardt on internal coordinates.
struct LmFunctor {
  using Scalar = double;
  const ResidualFunction& f;
  const std::vector<FreeParameter>& free;
  const std::vector<Transform>& transforms;
  std::vector<double> base;  // full parameter vector, free entries overwritten
  int threads;
  int budget;
  double horizon = 1.0;                    // < 1: the residuals of the first part of every run only
  const Eigen::MatrixXd* basis = nullptr;  // the residuals projected off its span (FitWithin)
  mutable std::atomic<int> evaluations{0};
  mutable double last_good_chi2 = 0;
  mutable bool budget_exhausted = false;
  mutable int diverged = 0;

  int inputs() const { return static_cast<int>(free.size()); }
  int values() const { return static_cast<int>(f.size()); }

  std::vector<double> Params(const Eigen::VectorXd& u) const {
    std::vector<double> p = base;
    for (std::size_t j = 0; j < free.size(); ++j) p[free[j].index] = transforms[j].ToParam(u[j]);
    return p;
  }

  // r(u); a diverging simulation is a point the fit must not take: a residual vector far worse
  // than any seen makes the trust region shrink.
  bool Residuals(const Eigen::VectorXd& u, Eigen::VectorXd& fvec) const {
    std::vector<double> r;
    ++evaluations;
    try {
      f.EvaluateWithin(Params(u), horizon, r);
    } catch (const NumericalError&) {
      ++diverged;
      const double level = std::sqrt(1e6 * std::max(last_good_chi2, 1.0) / values());
      fvec.setConstant(values(), level);
      return false;
    }
    fvec = Eigen::Map<Eigen::VectorXd>(r.data(), static_cast<Eigen::Index>(r.size()));
    if (basis != nullptr) fvec -= *basis * (basis->transpose() * fvec);
    return true;
  }

  int operator()(const Eigen::VectorXd& u, Eigen::VectorXd& fvec) const {
    if (evaluations >= budget) {
      budget_exhausted = true;
      return -1;
    }
    if (Residuals(u, fvec)) last_good_chi2 = fvec.squaredNorm();
    return 0;
  }

  // Forward differences in u, columns in parallel. The step (1e-3 of the scale) stays well
  // above the integrator's tolerance-level jitter (~1e-8 rad) relative to the sensitivities.
  int df(const Eigen::VectorXd& u, Eigen::MatrixXd& fjac) const {
    if (evaluations + inputs() > budget) {
      budget_exhausted = true;
      return -1;
    }
    Eigen::VectorXd f0;
    Residuals(u, f0);
    fjac.resize(values(), inputs());
    std::vector<char> ok(inputs(), 1);
    ParallelFor(inputs(), threads, [&](int j) {
      Eigen::VectorXd up = u, fj;
      const double h = 1e-3 * std::max(1.0, std::abs(u[j]));
      up[j] += h;
      ok[j] = Residuals(up, fj);
      fjac.col(j) = (fj - f0) / h;
    });
    for (int j = 0; j < inputs(); ++j) {
      if (!ok[j]) fjac.col(j).setZero();
    }
    return 0;
  }
};

// Moves each free parameter of `start` strictly inside its bounds (1e-3 of its scale), where
// the bound transforms have a slope, and returns the transforms LM works in.
std::vector<Transform> InsideBounds(const Model& model, const std::vector<FreeParameter>& free,
                                    std::vector<double>& start) {
  std::vector<Transform> transforms;
  for (const FreeParameter& fp : free) {
    const ParamSpec& spec = model.ParameterSpec(fp.index);
    double p = start[fp.index];
    const double margin = 1e-3 * fp.scale;
    if (std::isfinite(spec.lower)) p = std::max(p, spec.lower + margin);
    if (std::isfinite(spec.upper)) p = std::min(p, spec.upper - margin);
    start[fp.index] = p;
    transforms.push_back(Transform::For(spec, p, fp.scale));
  }
  return transforms;
}

}  // namespace

std::vector<double> FitWithin(const ResidualFunction& f, std::vector<double> start,
                              const std::vector<FreeParameter>& free, double horizon,
                              int max_evaluations, int& evaluations, const Eigen::MatrixXd* basis,
                              double* chi2) {
  const std::vector<Transform> transforms = InsideBounds(f.evaluator().model(), free, start);
  LmFunctor functor{f, free, transforms, start, 1, max_evaluations};
  functor.horizon = horizon;
  functor.basis = basis;
  auto chi2_at = [&](const std::vector<double>& p) {
    std::vector<double> r;
    ++functor.evaluations;
    f.EvaluateWithin(p, horizon, r);
    if (basis == nullptr) return ChiSquareWithin(r, f.progress(), horizon);
    const Eigen::Map<const Eigen::VectorXd> rv(r.data(), static_cast<Eigen::Index>(r.size()));
    // r is zero past the horizon, and so is every column of the basis
    return std::max(0.0, rv.squaredNorm() - (basis->transpose() * rv).squaredNorm());
  };
  const double chi2_start = chi2_at(start);  // NumericalError, DeadlineExceeded: to the caller
  functor.last_good_chi2 = chi2_start;
  Eigen::VectorXd u(static_cast<Eigen::Index>(free.size()));
  for (std::size_t j = 0; j < free.size(); ++j)
    u[j] = transforms[j].ToInternal(start[free[j].index]);
  Eigen::LevenbergMarquardt<LmFunctor> lm(functor);
  lm.parameters.ftol = lm.parameters.xtol = 1e-4;
  lm.parameters.maxfev = max_evaluations;
  lm.minimize(u);
  std::vector<double> reached = functor.Params(u);
  double chi2_reached = std::numeric_limits<double>::infinity();
  try {
    chi2_reached = chi2_at(reached);
  } catch (const NumericalError&) {
  }
  evaluations += functor.evaluations;
  const bool better = chi2_reached < chi2_start;  // never a worse point than the start
  if (chi2 != nullptr) *chi2 = better ? chi2_reached : chi2_start;
  return better ? reached : start;
}

FitResult FitParameters(const ResidualFunction& f, std::vector<double> start,
                        const std::vector<FreeParameter>& free, const FitOptions& options) {
  const Model& model = f.evaluator().model();
  const std::size_t m = free.size();
  FitResult result;
  result.residuals = f.size();
  const std::vector<Transform> transforms = InsideBounds(model, free, start);
  try {
    result.chi2_start = ChiSquare(f, start);
  } catch (const NumericalError& e) {
    result.status = FitStatus::kNumericalFailure;
    result.message = std::string("the start point cannot be simulated: ") + e.what();
    result.params = start;
    result.chi2 = result.chi2_start = std::numeric_limits<double>::infinity();
    return result;
  }
  LmFunctor functor{f, free, transforms, start, options.threads, options.max_evaluations};
  functor.last_good_chi2 = result.chi2_start;
  Eigen::VectorXd u(m);
  for (std::size_t j = 0; j < m; ++j) u[j] = transforms[j].ToInternal(start[free[j].index]);
  Eigen::LevenbergMarquardt<LmFunctor> lm(functor);
  lm.parameters.ftol = options.relative_tolerance;
  lm.parameters.xtol = options.relative_tolerance;
  lm.parameters.maxfev = options.max_evaluations;
  // A budget of 0 evaluates the start point only (its uncertainty analysis below).
  const auto status = options.max_evaluations > 0
                          ? lm.minimize(u)
                          : Eigen::LevenbergMarquardtSpace::RelativeReductionTooSmall;
  result.params = functor.Params(u);
  result.evaluations = functor.evaluations;
  using namespace Eigen::LevenbergMarquardtSpace;
  switch (status) {
    case RelativeReductionTooSmall:
    case RelativeErrorTooSmall:
    case RelativeErrorAndReductionTooSmall:
    case CosinusTooSmall:
    case FtolTooSmall:
    case XtolTooSmall:
    case GtolTooSmall:
      result.status = FitStatus::kConverged;
      result.message = "converged";
      break;
    default:
      result.status = FitStatus::kMaxEvaluations;
      result.message = "stopped after " + std::to_string(result.evaluations) +
                       " model evaluations without converging";
      break;
  }
  // The best point LM reached (it only accepts improving steps).
  try {
    result.chi2 = ChiSquare(f, result.params);
  } catch (const NumericalError& e) {
    result.params = start;
    result.chi2 = result.chi2_start;
    result.status = FitStatus::kNumericalFailure;
    result.message = std::string("the fitted point cannot be simulated: ") + e.what();
  }
  ++result.evaluations;
  if (result.chi2 > result.chi2_start) {  // never report a worse point than the start
    result.params = start;
    result.chi2 = result.chi2_start;
  }

  // Uncertainty in physical units: central differences in p at the solution (one-sided at a
  // bound), J_w = d r / d p, Cov = (J^T J)^-1 * max(1, chi2/(n-m)).
  const Eigen::Index n = static_cast<Eigen::Index>(f.size());
  Eigen::MatrixXd J(n, static_cast<Eigen::Index>(m));
  std::vector<char> jac_ok(m, 1);
  ParallelFor(static_cast<int>(m), options.threads, [&](int j) {
    const FreeParameter& fp = free[j];
    const ParamSpec& spec = model.ParameterSpec(fp.index);
    const double p = result.params[fp.index];
    double h = 1e-3 * fp.scale;
    double lo = p - h, hi = p + h;
    if (std::isfinite(spec.lower) && lo < spec.lower) lo = p;
    if (std::isfinite(spec.upper) && hi > spec.upper) hi = p;
    if (spec.integer) {  // a discrete parameter has no derivative; it is searched, not fitted
      J.col(j).setZero();
      return;
    }
    std::vector<double> pl = result.params, ph = result.params, rl, rh;
    pl[fp.index] = lo;
    ph[fp.index] = hi;
    try {
      f.Evaluate(pl, rl);
      f.Evaluate(ph, rh);
    } catch (const NumericalError&) {
      jac_ok[j] = 0;
      J.col(j).setZero();
      return;
    }
    for (Eigen::Index k = 0; k < n; ++k) J(k, j) = (rh[k] - rl[k]) / (hi - lo);
  });
  result.evaluations += static_cast<int>(2 * m);
  // Scaled Jacobian (columns per unit of each parameter's scale) for the identifiability test.
  Eigen::MatrixXd Js = J;
  for (std::size_t j = 0; j < m; ++j) Js.col(j) *= free[j].scale;
  const Eigen::MatrixXd A = Js.transpose() * Js;
  const double dof = std::max<double>(1.0, static_cast<double>(n) - static_cast<double>(m));
  const double variance_factor = std::max(1.0, result.chi2 / dof);
  // Covariance over the parameters the data see at all (a parameter that does not move chi2
  // must not make the others look confounded); singular there means truly confounded.
  std::vector<Eigen::Index> seen;
  for (std::size_t j = 0; j < m; ++j) {
    if (jac_ok[j] && !model.ParameterSpec(free[j].index).integer && A(j, j) > 1.0) {
      seen.push_back(static_cast<Eigen::Index>(j));
    }
  }
  Eigen::MatrixXd cov_scaled = Eigen::MatrixXd::Constant(m, m, std::nan(""));
  if (!seen.empty()) {
    const Eigen::Index ms = static_cast<Eigen::Index>(seen.size());
    Eigen::MatrixXd As(ms, ms);
    for (Eigen::Index a = 0; a < ms; ++a) {
      for (Eigen::Index b = 0; b < ms; ++b) As(a, b) = A(seen[a], seen[b]);
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(As);
    if (eig.eigenvalues().minCoeff() > 1e-12 * eig.eigenvalues().maxCoeff()) {
      const Eigen::MatrixXd Cs = As.inverse() * variance_factor;
      for (Eigen::Index a = 0; a < ms; ++a) {
        for (Eigen::Index b = 0; b < ms; ++b) cov_scaled(seen[a], seen[b]) = Cs(a, b);
      }
    }
  }
  result.correlation.assign(m, std::vector<double>(m, std::nan("")));
  for (std::size_t j = 0; j < m; ++j) {
    const FreeParameter& fp = free[j];
    const ParamSpec& spec = model.ParameterSpec(fp.index);
    FittedParameter out;
    out.name = model.ParameterName(fp.index);
    out.unit = spec.unit;
    out.start = start[fp.index];
    out.value = result.params[fp.index];
    out.std_error = std::sqrt(cov_scaled(j, j)) * fp.scale;
    // chi2 changes by less than 1 over a change of the whole scale: the data do not see it.
    const double curvature = A(j, j);
    if (!jac_ok[j]) {
      out.identifiable = false;
      out.problem = "the model diverges next to the fitted value, so its uncertainty is unknown";
    } else if (spec.integer) {
      out.std_error = 0;
    } else if (!(curvature > 1.0)) {
      out.identifiable = false;
      out.std_error = std::nan("");
      out.problem = "not identifiable: changing it by its whole scale (" +
                    FormatNumber(fp.scale, 4) + " " + spec.unit +
                    ") changes chi2 by less than 1, the data do not see it";
    } else if (!std::isfinite(out.std_error)) {
      out.identifiable = false;
      out.problem =
          "not identifiable on its own: it is confounded with other free parameters "
          "(the Jacobian is singular)";
    } else if (std::abs(out.value) < 2 * out.std_error) {
      // Determined, but consistent with zero: worth saying, not an identifiability problem.
      result.warnings.push_back(out.name + " = " + FormatNumber(out.value, 4) + " ± " +
                                FormatNumber(out.std_error, 4) + " " + spec.unit +
                                " is not significantly different from 0");
    }
    // On a bound: closer to it than a thousandth of the scale, or than one standard error
    // (the data cannot tell the estimate from the bound; the bound decides).
    double tol = 1e-3 * fp.scale;
    if (std::isfinite(out.std_error)) tol = std::max(tol, out.std_error);
    if (std::isfinite(spec.lower) && out.value - spec.lower <= tol) out.at_bound = "lower";
    if (std::isfinite(spec.upper) && spec.upper - out.value <= tol) out.at_bound = "upper";
    if (!out.at_bound.empty()) {
      const double bound = out.at_bound == "lower" ? spec.lower : spec.upper;
      result.warnings.push_back(out.name + " ended at its " + out.at_bound + " bound (" +
                                FormatNumber(bound, 4) + " " + spec.unit +
                                "): the data push it past what the bounds allow");
    }
    if (!out.identifiable) result.warnings.push_back(out.name + ": " + out.problem);
    result.fitted.push_back(std::move(out));
  }
  for (std::size_t a = 0; a < m; ++a) {
    for (std::size_t b = 0; b < m; ++b) {
      const double c = cov_scaled(a, b) / std::sqrt(cov_scaled(a, a) * cov_scaled(b, b));
      result.correlation[a][b] = c;
      if (b > a && std::abs(c) > 0.98) {
        result.warnings.push_back(result.fitted[a].name + " and " + result.fitted[b].name +
                                  " are correlated (r = " + FormatNumber(c, 4) +
                                  "): the data determine mainly a combination of them");
      }
    }
  }
  if (functor.diverged > 0) {
    result.warnings.push_back(std::to_string(functor.diverged) +
                              " trial points diverged in simulation and were rejected");
  }
  return result;
}

}  // namespace epsqc
