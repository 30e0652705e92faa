// The stepping loop does not touch the heap (Drake's "hot loop allocates nothing" test): every
// operator new in this binary is counted, and Simulation::Run() must add none.

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "core/effects/registry.hpp"
#include "core/sim/simulator.hpp"
#include "tests/support/test_util.hpp"

namespace {
std::atomic<long> g_allocations{0};
}

void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
// The nothrow forms too (std::get_temporary_buffer, e.g. in std::inplace_merge, uses them): all
// forms must be ours, or a block from the sanitizer's operator new reaches our delete's free().
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  ++g_allocations;
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new[](std::size_t size, const std::nothrow_t& tag) noexcept {
  return operator new(size, tag);
}
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace epsqc {
namespace {

long AllocationsDuringRun(const Model& model, const Excitation& excitation,
                          IntegratorKind integrator) {
  SimulationOptions options;
  options.integrator = integrator;
  Simulation simulation(model, model.nominal(), excitation,
                        SampleTimes(excitation.duration(), 1000), options);
  const long before = g_allocations.load();
  simulation.Run();
  const long during = g_allocations.load() - before;
  // The run did real work.
  EXPECT_GT(simulation.stats().steps, 100);
  return during;
}

TEST(HotLoop, AllocatesNothing) {
  const Profile& profile = testing::PaperProfile();
  // The nominal model, and one with every effect of the registry (its example; lugre_worm is in
  // the nominal model already).
  nlohmann::json all = ProfileToJson(profile)["model"];
  for (const EffectType& type : EffectTypes()) {
    if (profile.model.FindEffect(std::string(type.name)) < 0) {
      all["effects"].push_back(ExampleJson(type));
    }
  }
  const Model everything = Model::FromJson(all, "all effects");
  ASSERT_EQ(everything.effects().size(), EffectTypes().size());
  for (const Model* model : {&profile.model, &everything}) {
    for (const char* test : {"pulse", "chirp"}) {
      for (IntegratorKind integrator : {IntegratorKind::kAuto, IntegratorKind::kRk4}) {
        EXPECT_EQ(AllocationsDuringRun(*model, profile.Test(test).excitation, integrator), 0)
            << test << (integrator == IntegratorKind::kAuto ? " auto" : " rk4") << ", "
            << model->effects().size() << " effects";
      }
    }
  }
}

// The counter works: a run's output does allocate.
TEST(HotLoop, CounterSeesAllocations) {
  const long before = g_allocations.load();
  auto* v = new std::vector<double>(100);
  EXPECT_GT(g_allocations.load(), before);
  delete v;
}

}  // namespace
}  // namespace epsqc

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
