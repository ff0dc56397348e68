#include "core/rl/td_agent.h"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "core/approx/linear_q_function.h"
#include "core/approx/tile_coder.h"
#include "core/rl/exact_model.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/pendulum.h"
#include "core/util/checkpoint_codec.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

// A tabular Q over the 1-D states k + 0.5 (one tiling of unit tiles without displacement, so
// tile k holds state k + 0.5 alone), its values set exactly: an update with alpha = 1 puts
// Q(s, a) on its target.
std::unique_ptr<LinearQFunction> Tabular(const std::vector<std::vector<double>>& values) {
  TileCoderOptions coder;
  coder.lower = {0.0};
  coder.upper = {static_cast<double>(values.size())};
  coder.tiles = {static_cast<int>(values.size())};
  coder.num_tilings = 1;
  coder.displacement = TileDisplacement::kUniform;
  absl::StatusOr<std::unique_ptr<TileCoder>> projector = TileCoder::Create(coder);
  EXPECT_TRUE(projector.ok()) << projector.status();
  LinearQOptions options;
  options.num_actions = static_cast<int>(values.front().size());
  absl::StatusOr<std::unique_ptr<LinearQFunction>> q =
      LinearQFunction::Create(*std::move(projector), options);
  EXPECT_TRUE(q.ok()) << q.status();
  Features f;
  for (size_t s = 0; s < values.size(); ++s) {
    (*q)->Encode(std::vector<double>{s + 0.5}, &f);
    for (size_t a = 0; a < values[s].size(); ++a) (*q)->Update(f, a, values[s][a], 1.0);
  }
  return *std::move(q);
}

double Q(const QFunction& q, int s, int a) {
  Features f;
  q.Encode(std::vector<double>{s + 0.5}, &f);
  return q.Value(f, a);
}

std::vector<double> S(int s) { return {s + 0.5}; }

TdAgentOptions Greedy(TdRule rule) {
  TdAgentOptions options;
  options.rule = rule;
  options.epsilon.initial = 0.0;
  options.epsilon.minimum = 0.0;
  return options;
}

std::unique_ptr<TdAgent> MakeAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q) {
  absl::StatusOr<std::unique_ptr<TdAgent>> agent = TdAgent::Create(options, std::move(q));
  EXPECT_TRUE(agent.ok()) << agent.status();
  return *std::move(agent);
}

TEST(TdAgentTest, SarsaUpdatesByHandIncludingTerminalAndTruncation) {
  std::unique_ptr<TdAgent> agent =
      MakeAgent(Greedy(TdRule::kSarsa), Tabular({{1.0, 2.0}, {5.0, 3.0}, {0.0, 0.0}}));
  const QFunction& q = agent->q_function();
  // Greedy in s0 = {1, 2}: action 1.
  ASSERT_EQ(*agent->Start(S(0)), 1);
  // r = -1 into s1 = {5, 3}: a' = 0, delta = -1 + 0.98 * 5 - 2 = 1.9, Q(s0, 1) = 2 + 0.8 * 1.9.
  ASSERT_EQ(*agent->Step(-1.0, S(1)), 0);
  EXPECT_NEAR(Q(q, 0, 1), 3.52, 1e-12);
  // Terminal: no bootstrap. delta = 2 - Q(s1, 0) = -3, Q(s1, 0) = 5 - 2.4 = 2.6.
  ASSERT_TRUE(agent->End(2.0, S(2), /*terminal=*/true).ok());
  EXPECT_NEAR(Q(q, 1, 0), 2.6, 1e-12);
  EXPECT_DOUBLE_EQ(Q(q, 2, 0), 0.0);
  // Truncated: in s1 = {2.6, 3} the agent takes 1; the trial stops in s0 = {1, 3.52}, whose
  // value still counts: delta = -1 + 0.98 * 3.52 - 3 = -0.5504, Q(s1, 1) = 3 - 0.8 * 0.5504.
  ASSERT_EQ(*agent->Start(S(1)), 1);
  ASSERT_TRUE(agent->End(-1.0, S(0), /*terminal=*/false).ok());
  EXPECT_NEAR(Q(q, 1, 1), 2.55968, 1e-12);
  EXPECT_EQ(agent->counters().trials, 2);
  EXPECT_EQ(agent->counters().real_updates, 3);
  EXPECT_EQ(agent->counters().model_updates, 0);
}

TEST(TdAgentTest, QLearningBootstrapsWithTheMaximumWhileSarsaUsesTheActionTaken) {
  for (TdRule rule : {TdRule::kSarsa, TdRule::kQLearning}) {
    TdAgentOptions options;
    options.rule = rule;
    options.epsilon.initial = options.epsilon.minimum = 1.0;  // every action random
    options.seed = 5;
    std::unique_ptr<TdAgent> agent =
        MakeAgent(options, Tabular({{1.0, 2.0, 3.0}, {6.0, 4.0, 5.0}, {-1.0, 0.0, -2.0}}));
    const QFunction& q = agent->q_function();
    std::mt19937_64 rng(3);
    int s = 0;
    absl::StatusOr<int> a = agent->Start(S(s));
    ASSERT_TRUE(a.ok());
    int off_greedy = 0;
    for (int t = 0; t < 60; ++t) {
      const int next = static_cast<int>(rng() % 3);
      const double reward = static_cast<double>(t % 5) - 2.0;
      const double before = Q(q, s, *a);
      std::vector<double> next_values(3);
      for (int b = 0; b < 3; ++b) next_values[b] = Q(q, next, b);
      const int taken = *a;
      a = agent->Step(reward, S(next));
      ASSERT_TRUE(a.ok());
      const double best = *std::max_element(next_values.begin(), next_values.end());
      off_greedy += next_values[*a] < best;
      const double bootstrap = rule == TdRule::kSarsa ? next_values[*a] : best;
      // Q(s, a) after the update, unless (s, a) is also (s', a') and the update moved both.
      EXPECT_NEAR(Q(q, s, taken), before + 0.8 * (reward + 0.98 * bootstrap - before), 1e-12)
          << "step " << t;
      s = next;
    }
    EXPECT_GT(off_greedy, 10);  // the two rules were told apart many times
  }
}

TEST(TdAgentTest, CallsOutsideATrialAndBadStatesAreRejected) {
  std::unique_ptr<TdAgent> agent = MakeAgent(Greedy(TdRule::kSarsa), Tabular({{0.0}, {0.0}}));
  EXPECT_EQ(agent->Step(0.0, S(0)).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(agent->End(0.0, S(0), true).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(agent->Start(std::vector<double>{0.5, 1.0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(agent->Start(S(0)).ok());
  EXPECT_EQ(agent->Step(0.0, std::vector<double>{NAN}).status().code(),
            absl::StatusCode::kInvalidArgument);
  TdAgentOptions options;
  options.alpha = 0.0;
  EXPECT_NE(TdAgent::Create(options, Tabular({{0.0}})).status().message().find("alpha"),
            std::string::npos);
  options = {};
  options.planning.max_transitions = -2;
  EXPECT_NE(TdAgent::Create(options, Tabular({{0.0}})).status().message().find("max_transitions"),
            std::string::npos);
  EXPECT_FALSE(TdAgent::Create({}, nullptr).ok());
}

TEST(TdAgentTest, EpsilonFollowsTheScheduleByTrial) {
  std::unique_ptr<TdAgent> agent = MakeAgent({}, Tabular({{0.0, 1.0}}));
  for (int trial = 0; trial < 3; ++trial) {
    ASSERT_TRUE(agent->Start(S(0)).ok());
    EXPECT_DOUBLE_EQ(agent->epsilon(), std::max(0.1 * std::pow(0.99, trial), 0.001));
    ASSERT_TRUE(agent->End(0.0, S(0), true).ok());
  }
}

// The agent's checkpoint with its trial counter replaced and the size and checksum redone (the
// layout of td_agent.cc: magic, version, size, then the counters, trials first).
std::string WithTrials(const TdAgent& agent, int64_t trials) {
  std::string bytes;
  EXPECT_TRUE(agent.SaveState(&bytes).ok());
  bytes.resize(bytes.size() - 8);  // the checksum
  std::string field;
  CheckpointWriter(&field).PutI64(trials);
  bytes.replace(8 + 4 + 8, 8, field);
  CheckpointWriter(&bytes).PutU64(Fingerprint64(bytes));
  return bytes;
}

// A trial count past 2^31 used to be truncated to a negative int, and epsilon = initial *
// decay^n exceeded 1 (or was infinite); a count near INT64_MAX would overflow at the next
// Start. The first gives the schedule's floor, the second is refused as damaged.
TEST(TdAgentTest, HugeTrialCountsFromACheckpointKeepEpsilonInRange) {
  std::unique_ptr<TdAgent> agent = MakeAgent({}, Tabular({{0.0, 1.0}}));
  const std::string bytes = WithTrials(*agent, int64_t{1} << 31);
  ASSERT_TRUE(agent->RestoreState(bytes).ok());
  EXPECT_EQ(agent->counters().trials, int64_t{1} << 31);
  EXPECT_DOUBLE_EQ(agent->epsilon(), 0.001);
  ASSERT_TRUE(agent->Start(S(0)).ok());
  EXPECT_DOUBLE_EQ(agent->epsilon(), 0.001);
  ASSERT_TRUE(agent->End(0.0, S(0), true).ok());

  for (int64_t absurd : {std::numeric_limits<int64_t>::max(), int64_t{1} << 62}) {
    std::unique_ptr<TdAgent> fresh = MakeAgent({}, Tabular({{0.0, 1.0}}));
    const absl::Status s = fresh->RestoreState(WithTrials(*fresh, absurd));
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
    EXPECT_NE(s.message().find("counters.trials"), std::string::npos) << s;
    EXPECT_EQ(fresh->counters().trials, 0);
  }
  // The schedule itself takes any trial count.
  const EpsilonSchedule schedule;
  EXPECT_DOUBLE_EQ(schedule.At(int64_t{1} << 31), 0.001);
  EXPECT_DOUBLE_EQ(schedule.At(std::numeric_limits<int64_t>::max()), 0.001);
}

// A planning agent as a later engineer writes one: Dyna-like, N_m model transitions from the
// exact pendulum model per real step, recording what the hook was given.
class ExactDynaForTest : public TdAgent {
 public:
  ExactDynaForTest(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
                   const ExactModel& model, const StateSpace& space)
      : TdAgent(options, std::move(q)), model_(model), space_(space) {}

  struct Seen {
    bool has_transition;
    std::vector<double> state, current_state;
    int action, current_action, granted;
  };
  std::vector<Seen> seen;

  using TdAgent::ModelUpdate;
  using TdAgent::ModelUpdateTowards;
  using TdAgent::ValueOf;

 protected:
  absl::Status Plan(const PlanContext& context, PlanningBudget& budget) override {
    Seen record{context.has_transition,
                std::vector<double>(context.state.begin(), context.state.end()),
                std::vector<double>(context.current_state.begin(), context.current_state.end()),
                context.action,
                context.current_action,
                0};
    if (context.has_transition) {
      std::vector<double> s(2), next(2);
      while (budget.Next()) {
        SampleUniformState(space_, rng(), absl::MakeSpan(s));
        const int a = static_cast<int>(rng()() % 3);
        absl::StatusOr<ModelAnswer> answer = model_.Predict(s, a, absl::MakeSpan(next));
        if (!answer.ok()) return answer.status();
        if (!answer->accepted) {
          CountDiscarded();
          continue;
        }
        ModelUpdate(s, a, answer->reward, next, answer->terminal);
      }
      record.granted = budget.used();
    }
    seen.push_back(record);
    return absl::OkStatus();
  }

 private:
  const ExactModel& model_;
  const StateSpace& space_;
};

TEST(TdAgentTest, PlanHookSeesEachRealStepAndSpendsItsBudget) {
  absl::StatusOr<PendulumDynamics> dynamics = PendulumDynamics::Create();
  absl::StatusOr<PendulumTask> task = PendulumTask::Create();
  ASSERT_TRUE(dynamics.ok() && task.ok());
  absl::StatusOr<ExactModel> model = ExactModel::Create(*dynamics, *task);
  ASSERT_TRUE(model.ok());
  absl::StatusOr<std::unique_ptr<LinearQFunction>> q = MakeTileCodedQ(*task, {});
  ASSERT_TRUE(q.ok());
  ExactDynaForTest agent({}, *std::move(q), *model, task->state_space());

  const std::vector<double> s0 = {M_PI, 0.0}, s1 = {3.0, -0.5}, s2 = {2.9, -1.0};
  const int a0 = *agent.Start(s0);
  const int a1 = *agent.Step(-1.0, s1);
  ASSERT_TRUE(agent.End(-2.0, s2, false).ok());
  ASSERT_EQ(agent.seen.size(), 3u);
  EXPECT_FALSE(agent.seen[0].has_transition);
  EXPECT_EQ(agent.seen[0].current_state, s0);
  EXPECT_EQ(agent.seen[0].current_action, a0);
  EXPECT_TRUE(agent.seen[1].has_transition);
  EXPECT_EQ(agent.seen[1].state, s0);
  EXPECT_EQ(agent.seen[1].action, a0);
  EXPECT_EQ(agent.seen[1].current_state, s1);
  EXPECT_EQ(agent.seen[1].current_action, a1);
  EXPECT_EQ(agent.seen[2].state, s1);
  EXPECT_EQ(agent.seen[2].current_action, -1);
  EXPECT_EQ(agent.seen[1].granted, 3);
  EXPECT_EQ(agent.seen[2].granted, 3);
  EXPECT_EQ(agent.counters().real_updates, 2);
  EXPECT_EQ(agent.counters().model_updates, 6);  // N_m = 3 per real step, all accepted
  EXPECT_EQ(agent.counters().model_discarded, 0);
}

TEST(TdAgentTest, ModelUpdatesByHand) {
  const absl::StatusOr<PendulumDynamics> dynamics = PendulumDynamics::Create();
  const absl::StatusOr<PendulumTask> task = PendulumTask::Create();
  absl::StatusOr<ExactModel> model = ExactModel::Create(*dynamics, *task);
  ASSERT_TRUE(model.ok());
  ExactDynaForTest agent(Greedy(TdRule::kQLearning), Tabular({{1.0, 2.0}, {5.0, 3.0}, {0.0, 0.0}}),
                         *model, task->state_space());
  // Q-learning model update s0 --1--> s1, r = 0.5: delta = 0.5 + 0.98 * 5 - 2 = 3.4.
  EXPECT_NEAR(agent.ModelUpdate(S(0), 1, 0.5, S(1), false), 3.4, 1e-12);
  EXPECT_NEAR(Q(agent.q_function(), 0, 1), 2.0 + 0.8 * 3.4, 1e-12);
  // Terminal: delta = 0.5 - 1 for Q(s0, 0).
  EXPECT_NEAR(agent.ModelUpdate(S(0), 0, 0.5, S(1), true), -0.5, 1e-12);
  EXPECT_NEAR(Q(agent.q_function(), 0, 0), 0.6, 1e-12);
  // An explicit target (prioritized sweeping's r + gamma Q(s, a)): 0 + 0.98 * Q(s1, 1) = 2.94.
  const double target = 0.98 * agent.ValueOf(S(1), 1);
  EXPECT_DOUBLE_EQ(target, 2.94);
  EXPECT_NEAR(agent.ModelUpdateTowards(S(2), 1, target), 2.94, 1e-12);
  EXPECT_NEAR(Q(agent.q_function(), 2, 1), 0.8 * 2.94, 1e-12);
  EXPECT_EQ(agent.counters().model_updates, 3);
  EXPECT_EQ(agent.counters().real_updates, 0);
}

TEST(TdAgentTest, InterleavedEpisodesLearnIntoOneValueFunctionByHand) {
  std::unique_ptr<TdAgent> agent =
      MakeAgent(Greedy(TdRule::kSarsa), Tabular({{1.0, 2.0}, {5.0, 3.0}, {0.0, 4.0}, {0.0, 0.0}}));
  const QFunction& q = agent->q_function();
  TdAgent::Episode a, b;
  ASSERT_EQ(*agent->Start(a, S(0)), 1);  // s0 = {1, 2}
  ASSERT_EQ(*agent->Start(b, S(2)), 1);  // s2 = {0, 4}
  // a: (s0, 1) -> s1 = {5, 3}, a' = 0: Q(s0, 1) = 2 + 0.8 * (-1 + 0.98 * 5 - 2) = 3.52.
  ASSERT_EQ(*agent->Step(a, -1.0, S(1)), 0);
  EXPECT_NEAR(Q(q, 0, 1), 3.52, 1e-12);
  // b's pending pair is its own: (s2, 1) -> s1, Q(s2, 1) = 4 + 0.8 * (0.5 + 0.98 * 5 - 4) = 5.12.
  ASSERT_EQ(*agent->Step(b, 0.5, S(1)), 0);
  EXPECT_NEAR(Q(q, 2, 1), 5.12, 1e-12);
  // a ends in the goal: Q(s1, 0) = 5 + 0.8 * (2 - 5) = 2.6.
  ASSERT_TRUE(agent->End(a, 2.0, S(3), /*terminal=*/true).ok());
  EXPECT_NEAR(Q(q, 1, 0), 2.6, 1e-12);
  // b sees a's update of the shared Q(s1, 0): truncated in s0 = {1, 3.52},
  // Q(s1, 0) = 2.6 + 0.8 * (-1 + 0.98 * 3.52 - 2.6) = 2.47968.
  ASSERT_TRUE(agent->End(b, -1.0, S(0), /*terminal=*/false).ok());
  EXPECT_NEAR(Q(q, 1, 0), 2.47968, 1e-12);
  EXPECT_FALSE(a.in_trial());
  EXPECT_FALSE(b.in_trial());
  EXPECT_EQ(agent->counters().trials, 2);
  EXPECT_EQ(agent->counters().real_updates, 4);
}

TEST(TdAgentTest, EachEpisodeKeepsTheEpsilonOfItsStart) {
  std::unique_ptr<TdAgent> agent = MakeAgent({}, Tabular({{0.0, 1.0}}));
  const EpsilonSchedule schedule;
  EXPECT_DOUBLE_EQ(agent->epsilon(), schedule.At(0));  // the first trial's, before it starts
  TdAgent::Episode a, b;
  ASSERT_TRUE(agent->Start(a, S(0)).ok());
  ASSERT_TRUE(agent->Start(b, S(0)).ok());
  ASSERT_TRUE(agent->Start(S(0)).ok());  // the Agent interface's episode counts too
  EXPECT_EQ(a.epsilon(), schedule.At(0));
  EXPECT_EQ(b.epsilon(), schedule.At(1));
  EXPECT_EQ(agent->epsilon(), schedule.At(2));
  ASSERT_TRUE(agent->Step(a, 0.0, S(0)).ok());
  EXPECT_EQ(a.epsilon(), schedule.At(0));
  ASSERT_TRUE(agent->End(a, 0.0, S(0), true).ok());
  ASSERT_TRUE(agent->Start(a, S(0)).ok());
  EXPECT_EQ(a.epsilon(), schedule.At(3));
  EXPECT_EQ(agent->counters().trials, 4);
}

// Records, after every real update, the bootstrap value of state 1 = {0, 10}: 10 for a greedy
// policy, 0 whenever it explores action 0.
class BootstrapProbe : public TdAgent {
 public:
  BootstrapProbe(const TdAgentOptions& options, std::unique_ptr<QFunction> q)
      : TdAgent(options, std::move(q)) {}
  std::vector<double> seen;

 protected:
  absl::Status Plan(const PlanContext& context, PlanningBudget& budget) override {
    if (context.has_transition) seen.push_back(BootstrapValue(S(1)));
    return absl::OkStatus();
  }
};

TEST(TdAgentTest, PlanningUsesTheEpsilonOfTheEpisodeItPlansFor) {
  TdAgentOptions options;
  options.epsilon.initial = 1.0;  // trial 0 explores always, trial 1 practically never
  options.epsilon.decay = 1e-12;
  options.epsilon.minimum = 0.0;
  BootstrapProbe agent(options, Tabular({{0.0, 0.0}, {0.0, 10.0}}));
  TdAgent::Episode exploring, greedy;
  ASSERT_TRUE(agent.Start(exploring, S(0)).ok());
  ASSERT_TRUE(agent.Start(greedy, S(0)).ok());
  int explored = 0;
  for (int t = 0; t < 100; ++t) {
    ASSERT_TRUE(agent.Step(exploring, 0.0, S(0)).ok());
    ASSERT_TRUE(agent.Step(greedy, 0.0, S(0)).ok());
    ASSERT_EQ(agent.seen.size(), 2u * (t + 1));
    explored += agent.seen[2 * t] == 0.0;
    EXPECT_EQ(agent.seen[2 * t + 1], 10.0) << "step " << t;
  }
  EXPECT_GT(explored, 20);  // about half of 100
}

TEST(TdAgentTest, StartOnARunningEpisodeAbandonsItsTrial) {
  std::unique_ptr<TdAgent> agent =
      MakeAgent(Greedy(TdRule::kSarsa), Tabular({{1.0, 2.0}, {5.0, 3.0}, {0.0, 0.0}}));
  const QFunction& q = agent->q_function();
  TdAgent::Episode episode;
  ASSERT_EQ(*agent->Start(episode, S(0)), 1);
  ASSERT_EQ(*agent->Start(episode, S(1)), 0);  // (s0, 1) is never learned
  EXPECT_EQ(agent->counters().real_updates, 0);
  EXPECT_EQ(agent->counters().trials, 2);
  EXPECT_DOUBLE_EQ(Q(q, 0, 1), 2.0);
  // The pending pair is (s1, 0): terminal, Q(s1, 0) = 5 + 0.8 * (1 - 5) = 1.8.
  ASSERT_TRUE(agent->End(episode, 1.0, S(2), true).ok());
  EXPECT_NEAR(Q(q, 1, 0), 1.8, 1e-12);
  EXPECT_DOUBLE_EQ(Q(q, 0, 1), 2.0);
}

TEST(TdAgentTest, EpisodeCallsOutsideTheirTrialOrAgentAreRejected) {
  std::unique_ptr<TdAgent> agent = MakeAgent(Greedy(TdRule::kSarsa), Tabular({{0.0}, {0.0}}));
  std::unique_ptr<TdAgent> other = MakeAgent(Greedy(TdRule::kSarsa), Tabular({{0.0}, {0.0}}));
  TdAgent::Episode episode;
  EXPECT_EQ(agent->Step(episode, 0.0, S(0)).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(agent->End(episode, 0.0, S(0), true).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(agent->Start(episode, std::vector<double>{0.5, 1.0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(episode.in_trial());
  // The Agent interface's trial is not an explicit episode's, and an episode is its agent's.
  ASSERT_TRUE(agent->Start(S(0)).ok());
  EXPECT_EQ(agent->Step(episode, 0.0, S(0)).status().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(agent->Start(episode, S(0)).ok());
  const absl::Status foreign = other->Step(episode, 0.0, S(1)).status();
  EXPECT_EQ(foreign.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(foreign.message().find("another agent"), std::string::npos) << foreign;
  EXPECT_EQ(other->End(episode, 0.0, S(1), true).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(other->counters().real_updates, 0);
  EXPECT_EQ(agent->Step(episode, 0.0, std::vector<double>{NAN}).status().code(),
            absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(agent->End(episode, 0.0, S(1), true).ok());
  EXPECT_EQ(agent->Step(episode, 0.0, S(0)).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(agent->counters().real_updates, 1);
}

TEST(TdAgentTest, LearnTransitionUpdatesByHandWithoutPlanningOrTrials) {
  // Q-learning bootstraps with the maximum, SARSA at epsilon 0 with the greedy action: the same.
  for (TdRule rule : {TdRule::kQLearning, TdRule::kSarsa}) {
    BootstrapProbe agent(Greedy(rule), Tabular({{1.0, 2.0}, {5.0, 3.0}, {0.0, 0.0}}));
    const QFunction& q = agent.q_function();
    // (s0, 0) -> s1, r = 0.5: Q(s0, 0) = 1 + 0.8 * (0.5 + 0.98 * 5 - 1) = 4.52.
    ASSERT_TRUE(agent.LearnTransition(S(0), 0, 0.5, S(1), false).ok());
    EXPECT_NEAR(Q(q, 0, 0), 4.52, 1e-12);
    // Terminal: Q(s1, 1) = 3 + 0.8 * (2 - 3) = 2.2.
    ASSERT_TRUE(agent.LearnTransition(S(1), 1, 2.0, S(2), true).ok());
    EXPECT_NEAR(Q(q, 1, 1), 2.2, 1e-12);
    EXPECT_DOUBLE_EQ(Q(q, 0, 1), 2.0);
    EXPECT_TRUE(agent.seen.empty());  // no planning
    EXPECT_EQ(agent.counters().real_updates, 2);
    EXPECT_EQ(agent.counters().trials, 0);
    EXPECT_EQ(agent.counters().model_updates, 0);
  }
}

TEST(TdAgentTest, LearnTransitionOfSarsaBootstrapsWithTheEpsilonGreedyAction) {
  TdAgentOptions options;
  options.epsilon.initial = options.epsilon.minimum = 1.0;
  options.seed = 11;
  std::unique_ptr<TdAgent> agent = MakeAgent(options, Tabular({{1.0, 2.0, 3.0}, {6.0, 4.0, 5.0}}));
  std::mt19937_64 reference(11);
  for (int t = 0; t < 20; ++t) {
    const std::vector<double> next = {Q(agent->q_function(), 1, 0), Q(agent->q_function(), 1, 1),
                                      Q(agent->q_function(), 1, 2)};
    const double before = Q(agent->q_function(), 0, 2);
    const double bootstrap = next[EpsilonGreedyAction(next, 1.0, reference)];
    ASSERT_TRUE(agent->LearnTransition(S(0), 2, -1.0, S(1), false).ok());
    EXPECT_NEAR(Q(agent->q_function(), 0, 2), before + 0.8 * (-1.0 + 0.98 * bootstrap - before),
                1e-12)
        << "transition " << t;
  }
}

TEST(TdAgentTest, LearnTransitionRejectsBadArgumentsAndLearnsNothing) {
  std::unique_ptr<TdAgent> agent =
      MakeAgent(Greedy(TdRule::kSarsa), Tabular({{1.0, 2.0}, {3.0, 4.0}}));
  const struct {
    std::vector<double> state;
    int action;
    double reward;
    std::vector<double> next;
    const char* names;
  } bad[] = {
      {{0.5, 0.5}, 0, 0.0, S(1), "LearnTransition state"},
      {S(0), 0, 0.0, {NAN}, "LearnTransition next_state"},
      {S(0), -1, 0.0, S(1), "LearnTransition action"},
      {S(0), 2, 0.0, S(1), "LearnTransition action"},
      {S(0), 0, INFINITY, S(1), "LearnTransition reward"},
  };
  for (const auto& b : bad) {
    const absl::Status s = agent->LearnTransition(b.state, b.action, b.reward, b.next, false);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << b.names;
    EXPECT_NE(s.message().find(b.names), std::string::npos) << s;
  }
  EXPECT_EQ(agent->counters().real_updates, 0);
  EXPECT_DOUBLE_EQ(Q(agent->q_function(), 0, 0), 1.0);
}

TEST(TdAgentTest, ActReturnsValuesAndTheGreedyActionWithoutLearning) {
  std::unique_ptr<TdAgent> agent =
      MakeAgent(Greedy(TdRule::kSarsa), Tabular({{2.0, 2.0, 1.0}, {1.0, 3.0, 3.0}}));
  std::vector<double> values(3);
  EXPECT_EQ(*agent->Act(S(0), false, absl::MakeSpan(values)), 0);  // ties to the smallest index
  EXPECT_EQ(values, (std::vector<double>{2.0, 2.0, 1.0}));
  EXPECT_EQ(*agent->Act(S(1), true, absl::MakeSpan(values)), 1);  // epsilon 0: greedy
  EXPECT_EQ(values, (std::vector<double>{1.0, 3.0, 3.0}));
  EXPECT_EQ(agent->counters().trials, 0);
  EXPECT_EQ(agent->counters().real_updates, 0);
  EXPECT_DOUBLE_EQ(Q(agent->q_function(), 1, 2), 3.0);
  EXPECT_EQ(
      agent->Act(std::vector<double>{0.5, 0.5}, false, absl::MakeSpan(values)).status().code(),
      absl::StatusCode::kInvalidArgument);
  std::vector<double> short_values(2);
  const absl::Status s = agent->Act(S(0), false, absl::MakeSpan(short_values)).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("values"), std::string::npos) << s;
}

TEST(TdAgentTest, ActExploresAtTheCurrentEpsilonWithTheAgentsGenerator) {
  TdAgentOptions options;
  options.epsilon.initial = 0.5;
  options.epsilon.minimum = 0.0;
  options.epsilon.decay = 0.5;
  options.seed = 4;
  std::unique_ptr<TdAgent> agent = MakeAgent(options, Tabular({{1.0, 3.0, 2.0}}));
  std::mt19937_64 reference(4);
  std::vector<double> values(3);
  int explored = 0;
  for (int t = 0; t < 200; ++t) {
    if (t == 100) {  // the second trial's rate is 0.25 (each Start draws its action once)
      ASSERT_EQ(*agent->Start(S(0)), EpsilonGreedyAction(values, 0.5, reference));
      EXPECT_EQ(agent->epsilon(), 0.5);
      ASSERT_EQ(*agent->Start(S(0)), EpsilonGreedyAction(values, 0.25, reference));
      EXPECT_EQ(agent->epsilon(), 0.25);
    }
    const int action = *agent->Act(S(0), true, absl::MakeSpan(values));
    EXPECT_EQ(action, EpsilonGreedyAction(values, t < 100 ? 0.5 : 0.25, reference)) << t;
    explored += action != 1;
  }
  EXPECT_GT(explored, 20);
  EXPECT_EQ(agent->counters().real_updates, 0);
}

}  // namespace
}  // namespace dynamem
