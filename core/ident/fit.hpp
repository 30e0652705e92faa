#pragma once
/// Bounded nonlinear least squares of model parameters against measurements.
///
///   minimise  chi2(p) = sum over runs, channels c, samples k of ((y_ck - y_model,ck(p)) / s_c)^2
///
/// with s_c the noise level of channel c estimated from the data (EstimateNoise), so channels of
/// different units weigh by how well they are measured. The minimiser is Eigen's
/// Levenberg-Marquardt (the MINPACK port in unsupported/Eigen/NonLinearOptimization) on internal
/// coordinates that map onto the parameters' bounds (MINUIT's transforms: p = lo + (hi - lo) *
/// (sin u + 1) / 2 for two bounds, p = lo + s * (sqrt(u^2 + 1) - 1) for a lower bound), so every
/// evaluated model is admissible. Standard errors and correlations come from the Jacobian in
/// physical units at the solution: Cov = (J^T J)^-1 * max(1, chi2 / (n - m)).

#include <Eigen/Core>
#include <functional>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "core/ident/evaluation.hpp"

namespace epsqc {

/// A parameter the fit may change.
struct FreeParameter {
  std::size_t index = 0;  ///< in the model's parameter vector
  double scale = 1.0;     ///< typical magnitude [its unit]: sets the finite-difference step
};

/// Fitted parameter with its uncertainty and what the data say about it.
struct FittedParameter {
  std::string name;  ///< address, e.g. "rack_backlash.b"
  std::string unit;
  double start = 0, value = 0;
  double std_error = 0;      ///< 1-sigma, from the Jacobian (NaN when not identifiable)
  std::string at_bound;      ///< "", "lower" or "upper": the fit ended on a bound
  bool identifiable = true;  ///< false: the data do not determine this parameter
  std::string problem;       ///< why not identifiable, or the bound it hit, in words
};

enum class FitStatus {
  kConverged,        ///< the relative reduction of chi2 or of the step became negligible
  kMaxEvaluations,   ///< stopped at the evaluation budget before converging
  kNumericalFailure  ///< every trial diverged or the start could not be simulated
};

struct FitResult {
  FitStatus status = FitStatus::kConverged;
  std::string message;                           ///< status in words (why it stopped)
  std::vector<double> params;                    ///< full parameter vector at the solution
  std::vector<FittedParameter> fitted;           ///< the free parameters, in request order
  std::vector<std::vector<double>> correlation;  ///< between free parameters (m x m)
  double chi2_start = 0, chi2 = 0;               ///< weighted sums of squares before / after
  std::size_t residuals = 0;                     ///< n, number of weighted residuals
  int evaluations = 0;                           ///< model evaluations (all runs) spent
  std::vector<std::string> warnings;  ///< identifiability, bounds, correlations, in words
};

/// The weighted residual vector of a parameter set over all runs and compared channels.
class ResidualFunction {
 public:
  ResidualFunction(const Evaluator& evaluator, std::map<std::string, double> noise);
  std::size_t size() const { return size_; }
  /// r = (measured - model) / noise, concatenated run by run, channel by channel. Throws
  /// NumericalError if a simulation diverges.
  void Evaluate(std::span<const double> params, std::vector<double>& r) const;
  /// Only the residuals with progress() <= horizon, from a simulation that stops there; the
  /// others are set to 0 (r has size() entries).
  void EvaluateWithin(std::span<const double> params, double horizon, std::vector<double>& r) const;
  /// The same, with the model outputs kept (for reports).
  std::vector<Trace> Outputs(std::span<const double> params) const;
  const Evaluator& evaluator() const { return evaluator_; }
  const std::map<std::string, double>& noise() const { return noise_; }
  /// For each residual, how far into its run's test it lies: t / t_last of the run, in [0, 1].
  const std::vector<double>& progress() const { return progress_; }

 private:
  const Evaluator& evaluator_;
  std::map<std::string, double> noise_;
  std::size_t size_ = 0;
  std::vector<double> progress_;
};

/// Sum of r_k^2 over the residuals with progress_k <= horizon: the chi2 of the first part of
/// every run. A model whose trajectory is sensitive to a parameter (a gear rattling in a dead
/// zone: when each impact happens, and so everything after it, jumps with the width) has a chi2
/// that is rough over the whole test but smooth over its first part, where the trajectories
/// have not yet parted.
double ChiSquareWithin(const std::vector<double>& r, const std::vector<double>& progress,
                       double horizon);

struct FitOptions {
  int max_evaluations = 60;          ///< model evaluations (each simulates every run)
  int threads = 1;                   ///< Jacobian columns evaluated in parallel
  double relative_tolerance = 1e-4;  ///< on chi2 reduction and on the step
};

/// Fits `free` starting from `start` (a full parameter vector). Divergent trial points are
/// rejected (the step shrinks); never throws for numerical trouble, reports it in the result.
FitResult FitParameters(const ResidualFunction& f, std::vector<double> start,
                        const std::vector<FreeParameter>& free, const FitOptions& options = {});

/// Levenberg-Marquardt over the residuals of the first `horizon` (in (0, 1]) of every run only,
/// the simulations stopping there, with no uncertainty analysis: the start of a whole-test fit
/// whose chi2 is rough (a dead zone's impacts part the trajectories late in a run; early, the
/// chi2 is smooth in every parameter). Returns the best point reached (`start` if none is
/// better); `evaluations` grows by the simulations made. NumericalError at the start point and
/// DeadlineExceeded propagate. With `basis` (orthonormal columns over the residual vector's
/// layout, zero past the horizon), the residuals are projected off its span first: the chi2
/// left after the best linear readjustment of the parameters it spans (the screening's joint
/// parameters, core/ident/screening.hpp). With `chi2`, the chi2 of the point returned over the
/// horizon (projected like the fit's) is stored there: no simulation to find it again.
std::vector<double> FitWithin(const ResidualFunction& f, std::vector<double> start,
                              const std::vector<FreeParameter>& free, double horizon,
                              int max_evaluations, int& evaluations,
                              const Eigen::MatrixXd* basis = nullptr, double* chi2 = nullptr);

/// chi2 of a parameter set (NumericalError propagates).
double ChiSquare(const ResidualFunction& f, std::span<const double> params);

/// Runs fn(0..n-1) on up to `threads` threads (the caller's thread included).
void ParallelFor(int n, int threads, const std::function<void(int)>& fn);

/// A thread count as the options give it: `requested`, or every hardware thread (at least one)
/// for 0 or less.
int ThreadCount(int requested);

}  // namespace epsqc
