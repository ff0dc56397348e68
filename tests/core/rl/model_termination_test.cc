// The learned model's termination probability (against a brute-force count over the K nearest
// transitions), its reward clamp, its visited states, its full answers for a host; Dyna planning
// from visited states; and the refusal of updates that would overflow, with the counters' Q range.
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <set>
#include <utility>
#include <vector>

#include "core/model/student_t.h"
#include "core/rl/box_task.h"
#include "core/rl/dyna_agent.h"
#include "core/rl/environment.h"
#include "core/rl/learned_model.h"
#include "core/rl/runner.h"
#include "core/rl/tile_coded_q.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// s' = s + 0.1 u on [-1, 1]^2, u in {-1, +1} along both dimensions; failure beyond s0 = 0.5.
class DriftDynamics final : public Dynamics {
 public:
  int state_dim() const override { return 2; }
  int action_dim() const override { return 1; }
  double sample_time() const override { return 1.0; }
  absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                    absl::Span<double> next_state) const override {
    next_state[0] = state[0] + 0.1 * action[0];
    next_state[1] = state[1] - 0.05 * action[0];
    return absl::OkStatus();
  }
};

BoxTask DriftTask() {
  BoxTaskOptions box;
  box.space.lower = {-1.0, -1.0};
  box.space.upper = {1.0, 1.0};
  box.actions = {{-1.0}, {1.0}};
  box.safe = {{-kInf, -kInf}, {0.5, kInf}};
  box.start = {{-0.2, -0.2}, {0.2, 0.2}};
  box.max_steps = 50;
  return *BoxTask::Create(box);
}

struct Stored {
  std::vector<double> state;
  int action;
  std::vector<double> next;
  bool terminal;
  double reward;
};

// n random transitions of DriftTask (reward 10 s0, linear), each told whether it ended the trial.
std::vector<Stored> Fill(LearnedModel& model, const BoxTask& task, int n, double spread) {
  const DriftDynamics dynamics;
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-spread, spread);
  std::vector<Stored> stored;
  for (int i = 0; i < n; ++i) {
    Stored t{{u(rng) + 0.3, u(rng)}, i % 2, std::vector<double>(2), false, 0.0};
    EXPECT_TRUE(dynamics.Step(t.state, task.action(t.action), absl::MakeSpan(t.next)).ok());
    t.terminal = task.IsTerminal(t.next);
    t.reward = 10.0 * t.state[0];
    EXPECT_TRUE(model.Observe(t.state, t.action, t.reward, t.next, t.terminal).ok());
    stored.push_back(std::move(t));
  }
  return stored;
}

// The share of terminal transitions among the k nearest stored inputs [s, u] (1-norm).
double BruteForceShare(const std::vector<Stored>& stored, const BoxTask& task,
                       absl::Span<const double> s, int action, int k) {
  std::vector<std::pair<double, bool>> by_distance;
  for (const Stored& t : stored) {
    const double d = std::fabs(t.state[0] - s[0]) + std::fabs(t.state[1] - s[1]) +
                     std::fabs(task.action(t.action)[0] - task.action(action)[0]);
    by_distance.push_back({d, t.terminal});
  }
  std::sort(by_distance.begin(), by_distance.end());
  int terminal = 0;
  for (int i = 0; i < k; ++i) terminal += by_distance[i].second ? 1 : 0;
  return static_cast<double>(terminal) / k;
}

TEST(ModelTerminationTest, TheShareOfTerminalNeighbours) {
  const BoxTask task = DriftTask();
  // A task that does not know the failure: only the model's flags tell it.
  BoxTaskOptions blind = task.options();
  blind.safe = {};
  const BoxTask blind_task = *BoxTask::Create(blind);
  LearnedModelOptions options;
  options.k = 8;
  options.learn_termination = true;
  std::unique_ptr<LearnedModel> model = *LearnedModel::Create(blind_task, options);
  const std::vector<Stored> stored = Fill(*model, task, 400, 0.3);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0.0, 0.6);
  int fractional = 0;
  std::vector<double> next(2);
  for (int i = 0; i < 200; ++i) {
    const std::vector<double> s = {u(rng), u(rng) - 0.3};
    const int action = i % 2;
    const ModelAnswer answer = *model->Predict(s, action, absl::MakeSpan(next));
    ASSERT_TRUE(answer.accepted);
    const double share = BruteForceShare(stored, task, s, action, options.k);
    EXPECT_DOUBLE_EQ(answer.termination_probability, share);
    EXPECT_EQ(answer.terminal, share > 0.5);
    EXPECT_DOUBLE_EQ(model->Describe(s, action)->termination_probability, share);
    if (share > 0.0 && share < 1.0) ++fractional;
  }
  EXPECT_GT(fractional, 0);  // the boundary was probed
  // Off: the flags are kept but never read.
  std::unique_ptr<LearnedModel> off = *LearnedModel::Create(blind_task, LearnedModelOptions{});
  Fill(*off, task, 400, 0.3);
  const ModelAnswer answer = *off->Predict(std::vector<double>{0.45, 0.0}, 1, absl::MakeSpan(next));
  EXPECT_EQ(answer.termination_probability, 0.0);
  EXPECT_FALSE(answer.terminal);
}

TEST(ModelTerminationTest, ClampsTheRewardToTheObservedRange) {
  const BoxTask task = DriftTask();
  LearnedModelOptions options;
  options.k = 8;
  std::unique_ptr<LearnedModel> free = *LearnedModel::Create(task, options);
  options.clamp_reward = true;
  std::unique_ptr<LearnedModel> clamped = *LearnedModel::Create(task, options);
  const std::vector<Stored> stored = Fill(*free, task, 300, 0.1);  // s0 in [0.2, 0.4]
  Fill(*clamped, task, 300, 0.1);
  double lowest = kInf, highest = -kInf;
  for (const Stored& t : stored) {
    lowest = std::min(lowest, t.reward);
    highest = std::max(highest, t.reward);
  }
  EXPECT_EQ(clamped->reward_min(), lowest);
  EXPECT_EQ(clamped->reward_max(), highest);
  std::vector<double> next(2);
  // Extrapolated beyond the data, the linear reward 10 s0 leaves the observed range.
  for (const double s0 : {-0.5, 0.3, 0.9}) {
    const std::vector<double> s = {s0, 0.0};
    const double fitted = free->Predict(s, 0, absl::MakeSpan(next))->reward;
    EXPECT_NEAR(fitted, 10.0 * s0, 1e-9);
    EXPECT_EQ(clamped->Predict(s, 0, absl::MakeSpan(next))->reward,
              std::clamp(fitted, lowest, highest));
    EXPECT_EQ(clamped->Describe(s, 0)->reward, std::clamp(fitted, lowest, highest));
  }
}

TEST(ModelTerminationTest, DescribeLeadInsAgreesWithLeadIns) {
  const BoxTask task = DriftTask();
  LearnedModelOptions options;
  options.k = 8;
  options.learn_termination = true;
  options.clamp_reward = true;
  std::unique_ptr<LearnedModel> model = *LearnedModel::Create(task, options);
  Fill(*model, task, 400, 0.3);
  std::vector<ModelLeadIn> lead_ins;
  for (const double x : {0.1, 0.3, 0.5}) {
    const std::vector<double> target = {x, 0.05};
    ASSERT_TRUE(model->LeadIns(target, &lead_ins).ok());
    const std::vector<LeadInAnswer> answers = *model->DescribeLeadIns(target);
    ASSERT_EQ(answers.size(), lead_ins.size());
    for (size_t a = 0; a < answers.size(); ++a) {
      ASSERT_TRUE(lead_ins[a].accepted);
      EXPECT_TRUE(answers[a].reward_answered);
      EXPECT_EQ(answers[a].reward, lead_ins[a].reward);
      EXPECT_EQ(answers[a].termination_probability, lead_ins[a].termination_probability);
      EXPECT_EQ(answers[a].state.mean[0], lead_ins[a].state[0]);
      EXPECT_EQ(answers[a].state.mean[1], lead_ins[a].state[1]);
      EXPECT_GE(answers[a].reward_interval, 0.0);
    }
  }
  LearnedModelOptions no_lead_ins;
  no_lead_ins.lead_ins = false;
  EXPECT_EQ((*LearnedModel::Create(task, no_lead_ins))->DescribeLeadIns({0.0, 0.0}).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

// The k nearest stored transitions of (s, action) by the model's 1-norm over [s, u].
std::vector<const Stored*> Nearest(const std::vector<Stored>& stored, const BoxTask& task,
                                   absl::Span<const double> s, int action, int k) {
  std::vector<std::pair<double, const Stored*>> by_distance;
  for (const Stored& t : stored) {
    by_distance.push_back({std::fabs(t.state[0] - s[0]) + std::fabs(t.state[1] - s[1]) +
                               std::fabs(task.action(t.action)[0] - task.action(action)[0]),
                           &t});
  }
  std::sort(by_distance.begin(), by_distance.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<const Stored*> nearest;
  for (int i = 0; i < k; ++i) nearest.push_back(by_distance[i].second);
  return nearest;
}

TEST(ModelTerminationTest, TheTerminationIntervalIsTheMeansAndItsLimitDiscards) {
  const BoxTask task = DriftTask();
  BoxTaskOptions blind = task.options();
  blind.safe = {};
  const BoxTask blind_task = *BoxTask::Create(blind);
  LearnedModelOptions options;
  options.k = 8;
  options.learn_termination = true;
  std::unique_ptr<LearnedModel> free = *LearnedModel::Create(blind_task, options);
  options.termination_interval_limit = 0.4;
  std::unique_ptr<LearnedModel> limited = *LearnedModel::Create(blind_task, options);
  const std::vector<Stored> stored = Fill(*free, task, 400, 0.3);
  Fill(*limited, task, 400, 0.3);
  // The share p of K 0/1 values has the mean's interval t_{K-1} s / sqrt(K), s^2 = K p (1-p) /
  // (K - 1): t_{K-1} sqrt(p (1 - p) / (K - 1)).
  const double t = StudentTQuantile(1.0 - options.confidence, options.k - 1);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0.0, 0.6);
  int discarded = 0, kept = 0;
  std::vector<double> next(2);
  std::vector<ModelLeadIn> lead_ins;
  for (int i = 0; i < 200; ++i) {
    const std::vector<double> s = {u(rng), u(rng) - 0.3};
    const int action = i % 2;
    const double p = BruteForceShare(stored, task, s, action, options.k);
    const double expected = t * std::sqrt(p * (1.0 - p) / (options.k - 1));
    const ForwardAnswer described = *free->Describe(s, action);
    EXPECT_NEAR(described.termination_interval, expected, 1e-12);
    EXPECT_TRUE(described.prediction.accepted());
    ASSERT_TRUE(free->Predict(s, action, absl::MakeSpan(next))->accepted);
    const bool over = expected > options.termination_interval_limit;
    EXPECT_EQ(limited->Predict(s, action, absl::MakeSpan(next))->accepted, !over);
    const ForwardAnswer limited_described = *limited->Describe(s, action);
    EXPECT_EQ(limited_described.prediction.verdict,
              over ? Verdict::kIntervalTooWide : Verdict::kAccepted);
    if (over) {
      EXPECT_EQ(limited_described.prediction.failed_output, TerminationOutput(2));
    }
    (over ? discarded : kept) += 1;
    // A lead-in over the limit is discarded too.
    ASSERT_TRUE(limited->LeadIns(s, &lead_ins).ok());
    const std::vector<LeadInAnswer> answers = *limited->DescribeLeadIns(s);
    for (size_t a = 0; a < lead_ins.size(); ++a) {
      const double q = answers[a].termination_probability;
      EXPECT_NEAR(answers[a].termination_interval, t * std::sqrt(q * (1.0 - q) / (options.k - 1)),
                  1e-12);
      if (answers[a].termination_interval > options.termination_interval_limit) {
        EXPECT_FALSE(lead_ins[a].accepted);
        EXPECT_EQ(answers[a].state.verdict, Verdict::kIntervalTooWide);
      }
    }
  }
  EXPECT_GT(discarded, 0);  // the limit was probed on both sides
  EXPECT_GT(kept, 0);
}

TEST(ModelTerminationTest, GoalAndFailureRewardsFollowTheStoredEndings) {
  // A task that knows neither box but declares the rewards: step 0, goal +1, failure -1. The
  // model tells goal from failure by what each stored transition said.
  BoxTaskOptions declared = DriftTask().options();
  declared.safe = {};
  declared.reward.kind = RewardKind::kConstant;
  declared.reward.goal = 1.0;
  declared.reward.failure = -1.0;
  const BoxTask task = *BoxTask::Create(declared);
  LearnedModelOptions options;
  options.k = 8;
  options.learn_termination = true;
  options.known_reward = true;
  std::unique_ptr<LearnedModel> model = *LearnedModel::Create(task, options);
  // Ending beyond s0 = 0.5: a goal where s1 > 0, a failure elsewhere, not said for every fifth;
  // the observed reward of every ending is -5 (what an unsaid ending keeps).
  const DriftDynamics dynamics;
  std::mt19937_64 fill(9);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  std::vector<Stored> stored;
  std::vector<Ending> endings;
  for (int i = 0; i < 400; ++i) {
    Stored t{{u(fill) + 0.3, u(fill)}, i % 2, std::vector<double>(2), false, 0.0};
    ASSERT_TRUE(dynamics.Step(t.state, task.action(t.action), absl::MakeSpan(t.next)).ok());
    t.terminal = t.next[0] > 0.5;
    t.reward = t.terminal ? -5.0 : 0.0;
    const Ending ending = !t.terminal || i % 5 == 0 ? Ending::kUnsaid
                          : t.next[1] > 0.0         ? Ending::kGoal
                                                    : Ending::kFailure;
    ASSERT_TRUE(model
                    ->Observe(t.state, t.action, t.reward, t.next,
                              t.terminal ? Termination(ending) : Termination(false))
                    .ok());
    stored.push_back(std::move(t));
    endings.push_back(ending);
  }
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> q(0.0, 0.6);
  std::vector<double> next(2);
  int mixed = 0;
  for (int i = 0; i < 200; ++i) {
    const std::vector<double> s = {q(rng), q(rng) - 0.3};
    const int action = i % 2;
    double sum = 0.0;
    int goals = 0, failures = 0;
    for (const Stored* t : Nearest(stored, task, s, action, options.k)) {
      const Ending ending = endings[t - stored.data()];
      if (!t->terminal) continue;
      sum += ending == Ending::kGoal ? 1.0 : ending == Ending::kFailure ? -1.0 : -5.0;
      goals += ending == Ending::kGoal;
      failures += ending == Ending::kFailure;
    }
    const ModelAnswer answer = *model->Predict(s, action, absl::MakeSpan(next));
    ASSERT_TRUE(answer.accepted);
    // (1 - p) step + p mean(ending rewards) = sum / K with step 0.
    EXPECT_NEAR(answer.reward, sum / options.k, 1e-12);
    const ForwardAnswer described = *model->Describe(s, action);
    EXPECT_DOUBLE_EQ(described.goal_share, static_cast<double>(goals) / options.k);
    EXPECT_DOUBLE_EQ(described.failure_share, static_cast<double>(failures) / options.k);
    if (goals > 0 && failures > 0) ++mixed;
  }
  EXPECT_GT(mixed, 0);  // goal and failure neighbours met in one fit
}

// Dyna's planning states: with kVisited every one is a stored start state; uniform ones are not.
std::pair<int, int> PlanningStatesInMemory(PlanningStart start) {
  const BoxTask task = DriftTask();
  const DriftDynamics dynamics;
  TileCodedQOptions q;
  q.tiles = {10, 10};
  LearnedModelOptions model_options;
  model_options.k = 8;
  DynaOptions dyna;
  dyna.start = start;
  std::unique_ptr<DynaAgent> agent =
      *DynaAgent::Create(TdAgentOptions{}, *MakeTileCodedQ(task, q),
                         *LearnedModel::Create(task, model_options), task, dyna);
  std::vector<std::vector<double>> planned;
  agent->set_model_update_observer(
      [&](absl::Span<const double> s, int) { planned.emplace_back(s.begin(), s.end()); });
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 20; ++trial) EXPECT_TRUE(RunTrial(env, *agent, rng).ok());
  const auto& model = dynamic_cast<const LearnedModel&>(agent->model());
  std::set<std::vector<double>> visited;
  const Memory& memory = model.transitions().forward_memory();
  for (SampleId id = 0; id < static_cast<SampleId>(model.size()); ++id) {
    const absl::Span<const double> input = memory.input(id);
    visited.insert({input[0], input[1]});
  }
  int in_memory = 0;
  for (const std::vector<double>& s : planned) in_memory += visited.count(s) ? 1 : 0;
  return {in_memory, static_cast<int>(planned.size())};
}

TEST(DynaPlanningStartTest, VisitedStatesComeFromTheMemory) {
  const auto [visited_in, visited_all] = PlanningStatesInMemory(PlanningStart::kVisited);
  EXPECT_GT(visited_all, 100);
  EXPECT_EQ(visited_in, visited_all);
  const auto [uniform_in, uniform_all] = PlanningStatesInMemory(PlanningStart::kUniform);
  EXPECT_GT(uniform_all, 100);
  EXPECT_EQ(uniform_in, 0);
  DynaOptions bad;
  bad.perturbation = 2.0;
  EXPECT_NE(bad.Validate().message().find("perturbation"), absl::string_view::npos);
}

TEST(RefusedUpdateTest, AnUpdateThatWouldOverflowIsRefusedAndCounted) {
  const BoxTask task = DriftTask();
  TileCodedQOptions q;
  q.tiles = {4, 4};
  q.init_low = q.init_high = 0.0;
  TdAgentOptions options;
  options.alpha = 1.0;
  std::unique_ptr<TdAgent> agent = *TdAgent::Create(options, *MakeTileCodedQ(task, q));
  const std::vector<double> s = {0.0, 0.0};
  const double huge = std::numeric_limits<double>::max() / 2;
  ASSERT_TRUE(agent->LearnTransition(s, 0, -1.0, s, true).ok());
  EXPECT_EQ(agent->counters().q_min, -1.0);
  EXPECT_EQ(agent->counters().q_max, -1.0);
  // Weights of about huge are finite, but the sum of the 20 a Q value reads would overflow:
  // the update is refused and the value stays.
  ASSERT_TRUE(agent->LearnTransition(s, 0, huge, s, true).ok());
  EXPECT_EQ(agent->counters().refused_updates, 1);
  EXPECT_EQ(agent->counters().q_max, -1.0);
  std::vector<double> values(2);
  ASSERT_TRUE(agent->Act(s, false, absl::MakeSpan(values)).ok());
  EXPECT_EQ(values[0], -1.0);
  ASSERT_TRUE(agent->LearnTransition(s, 0, 0.5, s, true).ok());
  EXPECT_EQ(agent->counters().refused_updates, 1);
  EXPECT_EQ(agent->counters().q_max, 0.5);
  EXPECT_EQ(agent->counters().q_min, -1.0);
}

}  // namespace
}  // namespace dynamem
