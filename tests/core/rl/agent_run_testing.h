// Shared by the tests of the agents' host-facing API (episodes, off-trajectory learning,
// checkpoints): every kind of agent the factory builds, on the thesis' pendulum; an Agent that
// records what passes through it; and the exact bits of what an agent learned.
#ifndef DYNAMEM_TESTS_CORE_RL_AGENT_RUN_TESTING_H_
#define DYNAMEM_TESTS_CORE_RL_AGENT_RUN_TESTING_H_

#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "core/approx/linear_q_function.h"
#include "core/rl/agent.h"
#include "core/rl/agent_factory.h"
#include "core/rl/td_agent.h"
#include "core/rl/transition.h"

namespace dynamem {

inline constexpr AgentKind kEveryAgentKind[] = {AgentKind::kSarsa,  AgentKind::kQLearning,
                                                AgentKind::kDyna,   AgentKind::kPs,
                                                AgentKind::kLaDyna, AgentKind::kDynaExact};

// Forwards to a TdAgent's Agent interface and records every action it returns and every real
// transition it learns from, in order (the order its model observed them).
class RecordingAgent final : public Agent {
 public:
  explicit RecordingAgent(TdAgent& agent) : agent_(agent) {}

  absl::StatusOr<int> Start(absl::Span<const double> state) override {
    absl::StatusOr<int> action = agent_.Start(state);
    if (action.ok()) Remember(state, *action);
    return action;
  }
  absl::StatusOr<int> Step(double reward, absl::Span<const double> next_state) override {
    absl::StatusOr<int> action = agent_.Step(reward, next_state);
    if (action.ok()) {
      Record(reward, next_state, false);
      Remember(next_state, *action);
    }
    return action;
  }
  absl::Status End(double reward, absl::Span<const double> next_state, bool terminal) override {
    absl::Status status = agent_.End(reward, next_state, terminal);
    if (status.ok()) Record(reward, next_state, terminal);
    return status;
  }
  const AgentCounters& counters() const override { return agent_.counters(); }

  std::vector<int> actions;
  std::vector<Transition> transitions;

 private:
  void Remember(absl::Span<const double> state, int action) {
    state_.assign(state.begin(), state.end());
    action_ = action;
    actions.push_back(action);
  }
  void Record(double reward, absl::Span<const double> next_state, bool terminal) {
    transitions.push_back({state_, action_, reward,
                           std::vector<double>(next_state.begin(), next_state.end()), terminal});
  }

  TdAgent& agent_;
  std::vector<double> state_;
  int action_ = -1;
};

// The bits of every weight of a tile-coded agent's value function.
inline std::vector<uint64_t> WeightBits(const TdAgent& agent) {
  const auto& q = dynamic_cast<const LinearQFunction&>(agent.q_function());
  std::vector<uint64_t> bits;
  bits.reserve(static_cast<size_t>(q.projector().num_features()) * q.num_actions());
  for (uint32_t f = 0; f < q.projector().num_features(); ++f) {
    for (int a = 0; a < q.num_actions(); ++a) {
      const double w = q.weight(f, a);
      uint64_t b;
      std::memcpy(&b, &w, sizeof b);
      bits.push_back(b);
    }
  }
  return bits;
}

}  // namespace dynamem

#endif  // DYNAMEM_TESTS_CORE_RL_AGENT_RUN_TESTING_H_
