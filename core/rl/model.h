// Model: what a model-learning agent asks of its model of the environment (thesis Chapter 4):
// the forward answer (s, a) -> (s', r) for Dyna and Look-Ahead Dyna, and the lead-in pairs
// (s-bar, a) -> target of Algorithm 5 for prioritized sweeping, each accepted or discarded (its
// prediction interval over the limit, Section 4-3-1). The LLR transition model and the exact
// simulator (ExactModel, prediction interval 0) stand behind the same interface, so they are
// interchangeable in every agent. Thread safety: Observe mutates; the const queries may run
// concurrently with each other.
#ifndef DYNAMEM_CORE_RL_MODEL_H_
#define DYNAMEM_CORE_RL_MODEL_H_

#include <random>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/transition.h"

namespace dynamem {

// A forward answer. When !accepted, the model declined (no answer or an interval over the limit)
// and neither the other fields nor the next state written by Predict may be used.
struct ModelAnswer {
  bool accepted = false;
  // The reward of the transition, as the model predicts it (or the known reward function).
  double reward = 0.0;
  // The predicted next state ends the trial: a goal or failure state by the task's test, or a
  // learned termination probability over 0.5 (no trial goes on from it).
  bool terminal = false;
  // The probability that the transition ends the trial: 0 or 1 by the task's test, or the share
  // of terminal transitions among the neighbours (LearnedModelOptions::learn_termination). A
  // model update bootstraps on (1 - p) gamma Q(s', a'): the expected target, which stays within
  // the range of returns when the predicted reward does (a fit beside a failure predicts part
  // of the failure's reward and, with it, part of the termination).
  double termination_probability = 0.0;
};

// One candidate lead-in pair of Algorithm 5: `state` is predicted to lead to the target under
// `action`. Only accepted candidates may be used.
struct ModelLeadIn {
  int action = 0;
  bool accepted = false;
  // The reward of the transition state --action--> target, as the model predicts it.
  double reward = 0.0;
  // The probability that the transition ends the trial (the target is terminal), learned as
  // ModelAnswer::termination_probability; 0 without LearnedModelOptions::learn_termination (the
  // task's test on the target is the agent's then). The lead-in's update bootstraps on
  // (1 - p) gamma Q(target, a').
  double termination_probability = 0.0;
  absl::InlinedVector<double, 4> state;
};

class Model {
 public:
  virtual ~Model() = default;

  // Learns the real transition (state, action) -> (reward, next_state) and how it ended the
  // episode, if it did; a learned model stores it, an exact model ignores it. INVALID_ARGUMENT
  // (naming the field) on wrong sizes or non-finite values.
  virtual absl::Status Observe(absl::Span<const double> state, int action, double reward,
                               absl::Span<const double> next_state, Termination termination) = 0;

  // The forward answer for (state, action); writes the predicted next state into `next_state`
  // (state_dim entries). Errors are for invalid arguments only: a model that cannot answer says
  // so with accepted = false.
  virtual absl::StatusOr<ModelAnswer> Predict(absl::Span<const double> state, int action,
                                              absl::Span<double> next_state) const = 0;

  // Algorithm 5 for `target`: one candidate per discrete action, in action order, replacing the
  // contents of `lead_ins` (its capacity is reused). FAILED_PRECONDITION when a learned model
  // keeps no inverse (LearnedModelOptions::lead_ins), UNIMPLEMENTED when exact dynamics cannot
  // run backwards.
  virtual absl::Status LeadIns(absl::Span<const double> target,
                               std::vector<ModelLeadIn>* lead_ins) const = 0;

  // False when LeadIns can never answer (a learned model without its lead-in memory), so that
  // an agent that needs lead-ins can refuse the model when it is built.
  virtual bool answers_lead_ins() const { return true; }

  // Writes a state the system visited (a stored transition's start state, drawn uniformly) into
  // `state` (state_dim entries) and returns true; false when the model keeps no visited states
  // (an exact model, or an empty memory), and `state` is then unchanged.
  virtual bool SampleVisitedState(std::mt19937_64& rng, absl::Span<double> state) const {
    return false;
  }
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_MODEL_H_
