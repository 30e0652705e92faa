#include "core/sim/dynamics.hpp"

#include <algorithm>
#include <cmath>

#include "core/common/error.hpp"
#include "core/common/format.hpp"

namespace epsqc::sim {

Dynamics::Dynamics(const Model& model, std::span<const double> params, const Excitation& excitation)
    : model_(model),
      params_(params.begin(), params.end()),
      base_(MakeBaseParams(params_)),
      excitation_(excitation),
      n_(model.num_states()) {
  // Role lists, so the hot loop calls only the effects that take part in each stage, with
  // everything it passes them resolved once. Sensors act after the run (Simulator).
  unsigned mechanical = 0;
  for (std::size_t e = 0; e < model.effects().size(); ++e) {
    const Effect& effect = *model.effects()[e];
    const double* p = params_.data() + model.param_offset(e);
    if (const FrictionModifier* modifier = effect.friction_modifier()) {
      modifier_terms_.push_back({modifier, p});
      mechanical |= modifier->mechanical_dependencies();
      effects_read_input_ |= modifier->reads_input();
    } else if (const ForceEffect* force = effect.force()) {
      scratch_.push_back(force->MakeScratch(model));
      force_terms_.push_back({force, p, model.state_offset(e), scratch_.back().get(),
                              static_cast<int>(force->output_channels().size()),
                              !force->states().empty()});
      mechanical |= force->mechanical_dependencies();
      effects_read_input_ |= force->reads_input();
      any_effect_states_ |= force_terms_.back().has_states;
    }
  }
  // States the effects' terms depend on: their mechanical dependencies and their own states.
  for (int j = 0; j < kNumMechanicalStates; ++j) {
    if (mechanical & (1u << j)) effect_columns_.push_back(j);
  }
  for (int j = kNumMechanicalStates; j < n_; ++j) effect_columns_.push_back(j);
  // Jacobian of the nominal (linear) part: accelerations = M^-1 (-D q' - K q).
  base_jacobian_ = Matrix::Zero(n_, n_);
  for (int k = 0; k < 4; ++k) base_jacobian_(k, 4 + k) = 1.0;
  const BaseParams& b = base_;
  const double kr_r = b.k_r / b.r, kr_r2 = b.k_r / (b.r * b.r);
  base_jacobian_(kOmegaSw, kThetaSw) = -b.k_tb / b.J_sw;
  base_jacobian_(kOmegaSw, kThetaPg) = b.k_tb / b.J_sw;
  base_jacobian_(kOmegaSw, kOmegaSw) = -b.h_sw / b.J_sw;
  base_jacobian_(kOmegaPg, kThetaSw) = b.k_tb / b.J_pg;
  base_jacobian_(kOmegaPg, kThetaPg) = -(b.k_tb + b.k_r) / b.J_pg;
  base_jacobian_(kOmegaPg, kXr) = kr_r / b.J_pg;
  base_jacobian_(kOmegaPg, kOmegaPg) = -b.h_pg / b.J_pg;
  base_jacobian_(kVr, kThetaPg) = kr_r / b.m_r;
  base_jacobian_(kVr, kXr) = -kr_r2 / b.m_r;
  base_jacobian_(kVr, kVr) = -b.h_r / b.m_r;
  base_jacobian_(kOmegaEm, kOmegaEm) = -b.h_em / b.J_em;
}

void Dynamics::Jacobian(double t, std::size_t segment, const double* x, double* J) {
  Eigen::Map<Eigen::MatrixXd> jac(J, n_, n_);
  jac = base_jacobian_;
  if (model_.effects().empty()) return;
  const double T_in = Torque(t, segment);
  State xp = State::Map(x, n_);
  State g0(n_), g1(n_);
  EffectTerms(t, T_in, xp, g0);
  for (int j : effect_columns_) {
    const double dx = 1e-7 * (std::abs(x[j]) + state_scale_[j]);
    xp[j] = x[j] + dx;
    EffectTerms(t, T_in, xp, g1);
    xp[j] = x[j];
    jac.col(j) += (g1 - g0) / dx;
  }
}

void Dynamics::TimeDerivative(double t, std::size_t segment, const double* x, double* dfdt) {
  if (!effects_read_input_) {
    std::fill(dfdt, dfdt + n_, 0.0);
    dfdt[kOmegaPg] = base_.i / base_.J_pg * excitation_.TorqueRate(t, segment);
    return;
  }
  const double dt = 1e-6 * std::max(1.0, std::abs(t));
  State f1(n_), f2(n_);
  Derivatives(t + dt, segment, x, f1.data());
  Derivatives(t - dt, segment, x, f2.data());
  for (int j = 0; j < n_; ++j) dfdt[j] = (f1[j] - f2[j]) / (2 * dt);
}

void Dynamics::set_state_scale(const std::vector<double>& s) {
  state_scale_ = State::Map(s.data(), static_cast<Eigen::Index>(s.size()));
}

void Dynamics::Channels(double t, const double* x, double* row) {
  const std::size_t segment = excitation_.SegmentAt(t);
  State xdot(n_);
  Derivatives(t, segment, x, xdot.data());
  const double T_in = Torque(t, segment);
  row[kChT] = t;
  row[kChTin] = T_in;
  row[kChTtb] = base_.k_tb * (x[kThetaSw] - x[kThetaPg]);
  row[kChThetaSw] = x[kThetaSw];
  row[kChThetaPg] = x[kThetaPg];
  row[kChXr] = x[kXr];
  row[kChThetaEm] = x[kThetaEm];
  row[kChOmegaSw] = x[kOmegaSw];
  row[kChOmegaPg] = x[kOmegaPg];
  row[kChVr] = x[kVr];
  row[kChOmegaEm] = x[kOmegaEm];
  row[kChAlphaSw] = xdot[kOmegaSw];
  const Kinematics k = MakeKinematics(t, T_in, x);
  int c = kNumBaseChannels;  // effect outputs follow in effect order (OutputChannels)
  for (const ForceTerm& a : force_terms_) {
    a.effect->Outputs(k, a.params, x + a.state_offset, row + c, a.scratch);
    c += a.output_count;
  }
}

void Dynamics::CheckFinite(double t, const double* x, double fixed_step) const {
  for (int j = 0; j < n_; ++j) {
    if (!std::isfinite(x[j])) {
      throw NumericalError(t, model_.StateName(j),
                           "simulation diverged at t = " + FormatNumber(t, 6) + " s: state " +
                               model_.StateName(j) + " is not finite" + Advice(fixed_step));
    }
  }
}

double Dynamics::CheckStep(double t, std::size_t segment, const double* x, double fixed_step,
                           bool want_rate) {
  CheckFinite(t, x, fixed_step);
  if (!any_effect_states_) return 0.0;
  const Kinematics k = MakeKinematics(t, Torque(t, segment), x);
  double max_rate = 0.0;
  for (const ForceTerm& a : force_terms_) {
    if (!a.has_states) continue;
    const double* xe = x + a.state_offset;
    // Names are built only on failure: this runs every step and must not allocate.
    auto state_name = [&] { return model_.StateName(a.state_offset); };
    std::string problem;
    if (!a.effect->CheckState(k, a.params, xe, &problem)) {
      const std::string state = state_name();
      throw NumericalError(t, state,
                           "simulation diverged at t = " + FormatNumber(t, 6) + " s: state " +
                               state + ": " + problem + Advice(fixed_step));
    }
    if (!want_rate && fixed_step <= 0) continue;
    const double rate = a.effect->StiffRate(k, a.params, xe);
    max_rate = std::max(max_rate, rate);
    if (fixed_step > 0) {
      constexpr double kRk4RealStabilityLimit = 2.785;
      if (fixed_step * rate > kRk4RealStabilityLimit) {
        const std::string state = state_name();
        throw NumericalError(
            t, state,
            "simulation diverged at t = " + FormatNumber(t, 6) + " s: rk4 with step " +
                FormatNumber(fixed_step, 6) + " s is unstable on state " + state + " (decay rate " +
                FormatNumber(rate, 6) + " 1/s, h*rate = " + FormatNumber(fixed_step * rate, 6) +
                " > " + FormatNumber(kRk4RealStabilityLimit, 6) + ")" + Advice(fixed_step));
      }
    }
  }
  return max_rate;
}

std::string Dynamics::Advice(double fixed_step) {
  if (fixed_step > 0) {
    return " (fixed-step rk4 is unstable on the stiff LuGre bristle dynamics at high sliding "
           "speed: use --integrator auto, or a smaller --step)";
  }
  return "";
}

void Dynamics::EffectTerms(double t, double T_in, const State& x, State& g) {
  g.setZero();
  const Kinematics k = MakeKinematics(t, T_in, x.data());
  const GeneralizedForce f = EffectForces(k, x.data(), g.data());
  g[kOmegaSw] = f.tau_sw / base_.J_sw;
  g[kOmegaPg] = f.tau_pg / base_.J_pg;
  g[kVr] = f.f_r / base_.m_r;
  g[kOmegaEm] = f.tau_em / base_.J_em;
}

}  // namespace epsqc::sim
