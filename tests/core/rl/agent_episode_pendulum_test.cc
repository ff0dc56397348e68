// The host-facing API of every kind of agent on the thesis' pendulum: the Episode overloads drive
// an agent exactly as the Agent interface does (the interface in-process runs use), with learning
// deferred or not, and LearnTransition feeds a model-based agent's model without planning.
#include <memory>
#include <random>
#include <vector>

#include "agent_run_testing.h"
#include "core/rl/agent_factory.h"
#include "core/rl/environment.h"
#include "core/rl/learned_model.h"
#include "core/rl/prioritized_sweeping_agent.h"
#include "core/rl/runner.h"
#include "core/sim/pendulum.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

struct EpisodeRun {
  std::vector<double> rewards;  // per trial
  std::vector<int> steps;       // per trial
  std::vector<int> actions;
};

// How RunOnEpisode has the agent learn: at once, deferred and made by Learn while the
// environment steps (as the daemon does while the robot acts), or deferred and left to the
// next Step or End.
enum class Learning { kNow, kDeferredThenLearn, kDeferredLeftToNextCall };

// RunTrials' loop (core/rl/runner.cc), driving one explicit Episode.
EpisodeRun RunOnEpisode(Environment& env, TdAgent& agent, int trials, uint64_t seed,
                        Learning learning = Learning::kNow) {
  const TdAgent::Learning when =
      learning == Learning::kNow ? TdAgent::Learning::kNow : TdAgent::Learning::kDeferred;
  EpisodeRun run;
  std::mt19937_64 rng(seed);
  TdAgent::Episode episode;
  for (int t = 0; t < trials; ++t) {
    EXPECT_TRUE(env.Reset(rng).ok());
    absl::StatusOr<int> action = agent.Start(episode, env.state(), when);
    EXPECT_TRUE(action.ok()) << action.status();
    double reward = 0.0;
    int steps = 0;
    while (action.ok()) {
      run.actions.push_back(*action);
      absl::StatusOr<StepOutcome> outcome = env.Step(*action);
      if (learning == Learning::kDeferredThenLearn) {
        EXPECT_TRUE(agent.Learn(episode).ok());
      }
      EXPECT_TRUE(outcome.ok()) << outcome.status();
      if (!outcome.ok()) break;
      reward += outcome->reward;
      ++steps;
      if (outcome->ended()) {
        EXPECT_TRUE(agent.End(episode, outcome->reward, env.state(), outcome->terminal).ok());
        break;
      }
      action = agent.Step(episode, outcome->reward, env.state(), when);
      EXPECT_TRUE(action.ok()) << action.status();
    }
    run.rewards.push_back(reward);
    run.steps.push_back(steps);
  }
  return run;
}

std::unique_ptr<TdAgent> PendulumAgent(AgentKind kind, const PendulumTask& task,
                                       const PendulumDynamics& dynamics) {
  AgentConfig config;
  config.kind = kind;
  config.td.seed = 7;
  config.q.seed = 11;
  absl::StatusOr<std::unique_ptr<TdAgent>> agent = MakeAgent(config, task, &dynamics);
  EXPECT_TRUE(agent.ok()) << agent.status();
  return *std::move(agent);
}

TEST(AgentEpisodePendulumTest, EpisodeInterfaceMatchesTheAgentInterfaceBitForBit) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  constexpr int kTrials = 20;
  for (AgentKind kind : kEveryAgentKind) {
    SCOPED_TRACE(AgentKindName(kind));
    std::unique_ptr<TdAgent> by_agent = PendulumAgent(kind, task, dynamics);
    SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
    RecordingAgent recorder(*by_agent);
    RunOptions options;
    options.num_trials = kTrials;
    options.seed = 3;
    const std::vector<TrialRecord> records = *RunTrials(env, recorder, options);
    std::string agent_state;
    ASSERT_TRUE(by_agent->SaveState(&agent_state).ok());

    for (Learning learning :
         {Learning::kNow, Learning::kDeferredThenLearn, Learning::kDeferredLeftToNextCall}) {
      SCOPED_TRACE(static_cast<int>(learning));
      std::unique_ptr<TdAgent> by_episode = PendulumAgent(kind, task, dynamics);
      const EpisodeRun run = RunOnEpisode(env, *by_episode, kTrials, options.seed, learning);

      ASSERT_EQ(run.rewards.size(), records.size());
      for (int t = 0; t < kTrials; ++t) {
        EXPECT_EQ(run.rewards[t], records[t].reward) << "trial " << t;
        EXPECT_EQ(run.steps[t], records[t].steps) << "trial " << t;
      }
      EXPECT_EQ(run.actions, recorder.actions);
      const AgentCounters& a = by_agent->counters();
      const AgentCounters& e = by_episode->counters();
      EXPECT_EQ(a.trials, kTrials);
      EXPECT_EQ(e.trials, a.trials);
      EXPECT_EQ(e.real_updates, a.real_updates);
      EXPECT_EQ(e.model_updates, a.model_updates);
      EXPECT_EQ(e.model_discarded, a.model_discarded);
      EXPECT_EQ(by_episode->epsilon(), by_agent->epsilon());
      EXPECT_TRUE(WeightBits(*by_episode) == WeightBits(*by_agent));
      // The rest of the learned state too: the generator, and prioritized sweeping's queue.
      std::string episode_state;
      ASSERT_TRUE(by_episode->SaveState(&episode_state).ok());
      EXPECT_TRUE(episode_state == agent_state);
    }
  }
}

TEST(AgentEpisodePendulumTest, DeferredLearningWaitsForLearnAndAnswersAtOnce) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  std::unique_ptr<TdAgent> now = PendulumAgent(AgentKind::kPs, task, dynamics);
  std::unique_ptr<TdAgent> deferred = PendulumAgent(AgentKind::kPs, task, dynamics);
  TdAgent::Episode a, b;
  const std::vector<double> s0 = {M_PI, 0.0}, s1 = {3.1, -0.4}, s2 = {3.0, -0.9};
  ASSERT_EQ(*deferred->Start(b, s0, TdAgent::Learning::kDeferred), *now->Start(a, s0));
  EXPECT_EQ(deferred->counters().model_updates, 0);  // Start's planning is pending
  const auto before = WeightBits(*deferred);
  ASSERT_EQ(*deferred->Step(b, -3.0, s1, TdAgent::Learning::kDeferred), *now->Step(a, -3.0, s1));
  EXPECT_EQ(deferred->counters().real_updates, 0);
  EXPECT_TRUE(WeightBits(*deferred) == before);  // answered, nothing learned yet
  ASSERT_TRUE(deferred->Learn(b).ok());
  EXPECT_EQ(deferred->counters().real_updates, 1);
  EXPECT_TRUE(WeightBits(*deferred) == WeightBits(*now));
  EXPECT_TRUE(deferred->Learn(b).ok());  // nothing pending: nothing happens
  EXPECT_EQ(deferred->counters().real_updates, 1);
  ASSERT_TRUE(deferred->End(b, -2.0, s2, false).ok());
  ASSERT_TRUE(now->End(a, -2.0, s2, false).ok());
  EXPECT_EQ(deferred->counters().real_updates, now->counters().real_updates);
  EXPECT_EQ(deferred->counters().model_updates, now->counters().model_updates);
  EXPECT_TRUE(WeightBits(*deferred) == WeightBits(*now));
  // Learning pending for one agent is not made by another.
  std::unique_ptr<TdAgent> other = PendulumAgent(AgentKind::kPs, task, dynamics);
  ASSERT_TRUE(deferred->Start(b, s0, TdAgent::Learning::kDeferred).ok());
  EXPECT_EQ(other->Learn(b).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(deferred->Learn(b).ok());
}

TEST(AgentEpisodePendulumTest, LearnTransitionFeedsTheModelWithoutPlanning) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  const std::vector<double> s = {3.0, -0.5}, a_next = {2.9, -1.0};
  for (AgentKind kind : {AgentKind::kDyna, AgentKind::kPs, AgentKind::kLaDyna}) {
    SCOPED_TRACE(AgentKindName(kind));
    std::unique_ptr<TdAgent> agent = PendulumAgent(kind, task, dynamics);
    auto& model_based = dynamic_cast<ModelBasedAgent&>(*agent);
    const auto& model = dynamic_cast<const LearnedModel&>(model_based.model());
    for (int i = 0; i < 10; ++i) {
      const std::vector<double> next = {a_next[0] + 0.01 * i, a_next[1]};
      ASSERT_TRUE(agent->LearnTransition(s, i % 3, -1.0, next, false).ok());
    }
    EXPECT_EQ(model.size(), 10u);
    EXPECT_EQ(agent->counters().real_updates, 10);
    EXPECT_EQ(agent->counters().model_updates, 0);
    EXPECT_EQ(agent->counters().model_discarded, 0);
    EXPECT_EQ(agent->counters().trials, 0);
    EXPECT_EQ(model_based.last_planned(), 0);
    if (kind == AgentKind::kPs) {
      EXPECT_TRUE(dynamic_cast<const PrioritizedSweepingAgent&>(*agent).queue().empty());
    }
    // A rejected transition reaches neither the model nor the value function.
    const absl::Status s_bad = agent->LearnTransition(s, 0, -1.0, {NAN, 0.0}, false);
    EXPECT_EQ(s_bad.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(model.size(), 10u);
    EXPECT_EQ(agent->counters().real_updates, 10);
  }
}

}  // namespace
}  // namespace dynamem
