// RemoteTask: the task of a system that runs at a client (a robot, a remote simulator): a host
// knows its state space, actions, optional goal boxes and safe box and, when declared, its
// reward; not its dynamics nor its start state. SessionConfig: everything a host builds a
// learning session from. Plain values; RemoteTask is immutable and thread-safe.
#ifndef DYNAMEM_CORE_RL_REMOTE_TASK_H_
#define DYNAMEM_CORE_RL_REMOTE_TASK_H_

#include <optional>
#include <random>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/agent_factory.h"
#include "core/rl/box_task.h"
#include "core/rl/learned_model.h"
#include "core/rl/task.h"

namespace dynamem {

struct RemoteTaskOptions {
  // Bounds and periodic flags, one entry per state dimension.
  StateSpace space;
  // One name per state dimension ("" for none), for the host's display only.
  std::vector<std::string> names;
  // The input vector of each discrete action, all of one size.
  std::vector<std::vector<double>> actions;
  // The open goal box lower < x < upper, one bound per state dimension; both empty: no state
  // is terminal.
  std::vector<double> goal_lower;
  std::vector<double> goal_upper;
  // Further goal boxes, closed (StateBox; a bound may be infinite). Default none.
  std::vector<StateBox> goals;
  // Leaving this closed box is a failure; empty (default): no failure region.
  StateBox safe;
  // The reward when the session declares it; kLearned (default): the model predicts it.
  KnownReward reward;
};

// Start writes the middle of the state space (only an Environment calls it, and a host has
// none); Reward is the declared reward (ChargeKnownReward), 0 when it is learned.
class RemoteTask final : public Task {
 public:
  // The options are checked by their producer (proto/convert/options.h).
  explicit RemoteTask(const RemoteTaskOptions& options);

  void Start(std::mt19937_64& rng, absl::Span<double> state) const override;
  double Reward(absl::Span<const double> state, int action,
                absl::Span<const double> next_state) const override;
  // In a goal box or outside the safe box, periodic dimensions wrapped into [lower, upper)
  // first.
  bool IsTerminal(absl::Span<const double> state) const override;
  std::optional<double> EndingReward(Ending ending) const override {
    return DeclaredEndingReward(reward_, ending);
  }
  bool InGoal(absl::Span<const double> state) const;
  bool IsFailure(absl::Span<const double> state) const;
  // True unless the reward is learned (LearnedModelOptions::known_reward).
  bool reward_known() const { return reward_.kind != RewardKind::kLearned; }

 private:
  std::vector<double> goal_lower_;
  std::vector<double> goal_upper_;
  std::vector<StateBox> goals_;
  StateBox safe_;
  KnownReward reward_;
};

// A hosted session: its task, its LLR model's options (used for the session's own model when
// the agent has none, and equal to agent->model otherwise) and its agent (unset: model only;
// agent->limit is kNone, the limit being model.interval_limit).
struct SessionConfig {
  RemoteTaskOptions task;
  LearnedModelOptions model;
  std::optional<AgentConfig> agent;
};

// The config under which a host's agent learns what MakeAgent(agent, task) learns in-process:
// `task`'s state space and actions with the dimensions' `names` and the goal box, agent.limit
// as values, the rule that MakeAgent gives sarsa and qlearning, MakeTileCodedQ's default
// tiles written out. INVALID_ARGUMENT when agent.limit does not fit the task.
absl::StatusOr<SessionConfig> MakeSessionConfig(const Task& task, std::vector<std::string> names,
                                                std::vector<double> goal_lower,
                                                std::vector<double> goal_upper,
                                                const AgentConfig& agent);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_REMOTE_TASK_H_
