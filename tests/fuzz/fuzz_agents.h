// The agents of checkpoint_fuzz and of its seeds (fuzz_corpus): small ones of every kind that
// keeps a checkpoint (2 tilings of 3 x 3 tiles, a sweep queue of 8) on the pendulum task, so
// that a checkpoint is a few hundred bytes. Pure functions; the task and dynamics are shared
// constants that outlive every agent.
#ifndef DYNAMEM_TESTS_FUZZ_FUZZ_AGENTS_H_
#define DYNAMEM_TESTS_FUZZ_FUZZ_AGENTS_H_

#include <cstdlib>
#include <memory>

#include "core/rl/agent_factory.h"
#include "core/sim/pendulum.h"

namespace dynamem::fuzz {

inline constexpr AgentKind kFuzzAgentKinds[] = {
    AgentKind::kSarsa, AgentKind::kQLearning, AgentKind::kDyna, AgentKind::kPs, AgentKind::kLaDyna};
inline constexpr int kNumFuzzAgentKinds = 5;

inline const PendulumDynamics& FuzzDynamics() {
  static const PendulumDynamics* const dynamics = new PendulumDynamics(*PendulumDynamics::Create());
  return *dynamics;
}
inline const PendulumTask& FuzzTask() {
  static const PendulumTask* const task = new PendulumTask(*PendulumTask::Create());
  return *task;
}

inline std::unique_ptr<TdAgent> MakeFuzzAgent(AgentKind kind) {
  AgentConfig config;
  config.kind = kind;
  config.q.tiles = {3, 3};
  config.q.num_tilings = 2;
  config.ps.queue_capacity = 8;
  absl::StatusOr<std::unique_ptr<TdAgent>> agent = MakeAgent(config, FuzzTask(), &FuzzDynamics());
  if (!agent.ok()) std::abort();  // a fixed, valid configuration
  return *std::move(agent);
}

}  // namespace dynamem::fuzz

#endif  // DYNAMEM_TESTS_FUZZ_FUZZ_AGENTS_H_
