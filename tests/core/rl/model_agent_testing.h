// Shared set-up of the model-based agent tests: the thesis' pendulum, a tile-coded Q, and a
// greedy (epsilon 0) reference value function with the same seed to replay updates by hand.
#ifndef DYNAMEM_TESTS_CORE_RL_MODEL_AGENT_TESTING_H_
#define DYNAMEM_TESTS_CORE_RL_MODEL_AGENT_TESTING_H_

#include <memory>
#include <vector>

#include "core/approx/linear_q_function.h"
#include "core/rl/epsilon_greedy.h"
#include "core/rl/td_agent.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/pendulum.h"

namespace dynamem {

inline TdAgentOptions GreedyOptions() {
  TdAgentOptions options;
  options.epsilon.initial = 0.0;
  options.epsilon.minimum = 0.0;
  return options;
}

inline std::unique_ptr<LinearQFunction> PendulumQ(const PendulumTask& task, uint64_t seed = 1) {
  TileCodedQOptions q;
  q.seed = seed;
  return *MakeTileCodedQ(task, q);
}

// Q(s, .) of a value function.
inline std::vector<double> ValuesAt(const QFunction& q, absl::Span<const double> s) {
  Features f;
  q.Encode(s, &f);
  std::vector<double> values(q.num_actions());
  q.Values(f, absl::MakeSpan(values));
  return values;
}

inline int GreedyAt(const QFunction& q, absl::Span<const double> s) {
  return GreedyAction(ValuesAt(q, s));
}

// Q(s, a) towards `target` with the thesis' alpha; returns delta.
inline double UpdateTowards(QFunction& q, absl::Span<const double> s, int a, double target) {
  Features f;
  q.Encode(s, &f);
  return q.Update(f, a, target, TdAgentOptions().alpha);
}

}  // namespace dynamem

#endif  // DYNAMEM_TESTS_CORE_RL_MODEL_AGENT_TESTING_H_
