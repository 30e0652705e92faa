// The expression effect (core/effects/expression.cpp, muParser) on arbitrary expression text:
// the paper model with one expression force on the rack, built and simulated for 10 ms. Only
// InputError (it does not compile, reads an unknown name), NumericalError (it diverges) or the
// deadline may end it.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/common/error.hpp"
#include "core/model/excitation.hpp"
#include "core/model/model.hpp"
#include "core/sim/simulator.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const char* kTargets[] = {"tau_sw", "tau_pg", "f_r", "tau_em"};
  const std::string expr(reinterpret_cast<const char*>(data) + 1, size - 1);
  nlohmann::json model = epsqc::Model::Paper().ToJson();
  model["effects"].push_back({{"type", "expression"},
                              {"name", "fuzz"},
                              {"target", kTargets[data[0] % 4]},
                              {"expr", expr},
                              {"params", {{"k", 1.5}}}});
  try {
    const epsqc::Model m = epsqc::Model::FromJson(model, "fuzz", "model");
    epsqc::SimulationOptions options;
    options.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(100);
    (void)epsqc::Simulate(m, epsqc::Excitation::Pulse(0.1, 0.001, 0.005, 0.01), 1000, options);
  } catch (const epsqc::InputError&) {
  } catch (const epsqc::NumericalError&) {
  } catch (const epsqc::DeadlineExceeded&) {
  }
  return 0;
}
