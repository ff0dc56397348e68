// Agent: the learner in the control loop. Per trial: Start with the start state (returns the
// first action), then for every transition either Step (the trial goes on: returns the next
// action) or, for the last one, End (the goal was reached or the step limit hit). The counters
// tell how much learning a run did, for the thesis' Table 4-2. An agent is a stateful object
// driven by one thread.
#ifndef DYNAMEM_CORE_RL_AGENT_H_
#define DYNAMEM_CORE_RL_AGENT_H_

#include <cstdint>
#include <limits>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace dynamem {

struct AgentCounters {
  int64_t trials = 0;           // trials started
  int64_t real_updates = 0;     // value-function updates from real transitions
  int64_t model_updates = 0;    // value-function updates from accepted model answers
  int64_t model_discarded = 0;  // model answers discarded (prediction interval over its limit)
  // Not in the agent's checkpoints (they restart with a restored agent):
  // TD updates refused because a weight would have left the finite doubles (a runaway value
  // function: a diverging planner, or rewards too large); the value function is then unchanged.
  int64_t refused_updates = 0;
  // The least and the largest Q(s, a) an update left (real or model updates), infinite before
  // the first: a value outside the range of possible returns shows divergence.
  double q_min = std::numeric_limits<double>::infinity();
  double q_max = -std::numeric_limits<double>::infinity();
};

class Agent {
 public:
  virtual ~Agent() = default;

  // Begins a trial in `state`; returns the action to apply.
  virtual absl::StatusOr<int> Start(absl::Span<const double> state) = 0;
  // Learns from the outcome of the last action, `reward` and the state reached, when the trial
  // goes on; returns the next action.
  virtual absl::StatusOr<int> Step(double reward, absl::Span<const double> next_state) = 0;
  // Learns from the last transition of a trial: `terminal` when `next_state` is in the goal
  // (its value is not bootstrapped), false when the step limit truncated the trial (it is).
  virtual absl::Status End(double reward, absl::Span<const double> next_state, bool terminal) = 0;

  virtual const AgentCounters& counters() const = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_AGENT_H_
