#include "core/rl/learned_model.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <random>
#include <tuple>
#include <vector>

#include "Eigen/Dense"
#include "core/sim/pendulum.h"
#include "core/util/angle.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

// A known linear system s' = A s + B u on [-1, 1]^2 (not periodic), u in {-1, 0, 1}, with the
// linear reward r = c^T s + d u, so that LLR is exact and its intervals are 0.
class LinearTask final : public Task {
 public:
  LinearTask() : Task(StateSpace{{-1.0, -1.0}, {1.0, 1.0}, {}}, {{-1.0}, {0.0}, {1.0}}, 100) {
    a_ << 0.9, 0.2, -0.1, 0.8;
    b_ << 0.3, -0.5;
  }
  void Start(std::mt19937_64&, absl::Span<double> state) const override {
    state[0] = state[1] = 0.0;
  }
  double Reward(absl::Span<const double> state, int action,
                absl::Span<const double>) const override {
    return 0.5 * state[0] - 0.25 * state[1] + 0.1 * this->action(action)[0];
  }
  bool IsTerminal(absl::Span<const double> state) const override {
    return std::abs(state[0]) + std::abs(state[1]) < 0.01;
  }
  Eigen::Vector2d Next(const Eigen::Vector2d& s, int action) const {
    return a_ * s + b_ * this->action(action)[0];
  }
  const Eigen::Matrix2d& a() const { return a_; }
  const Eigen::Vector2d& b() const { return b_; }

 private:
  Eigen::Matrix2d a_;
  Eigen::Vector2d b_;
};

std::unique_ptr<LearnedModel> FilledLinearModel(const LinearTask& task,
                                                const LearnedModelOptions& options, int n) {
  std::unique_ptr<LearnedModel> model = *LearnedModel::Create(task, options);
  std::mt19937_64 rng(7);
  std::vector<double> s(2);
  for (int i = 0; i < n; ++i) {
    SampleUniformState(task.state_space(), rng, absl::MakeSpan(s));
    const int a = i % 3;
    const Eigen::Vector2d next = task.Next({s[0], s[1]}, a);
    const std::vector<double> ns = {next[0], next[1]};
    EXPECT_TRUE(model->Observe(s, a, task.Reward(s, a, ns), ns, false).ok());
  }
  return model;
}

TEST(LearnedModelTest, LeadInsOfALinearSystemAreTheInverse) {
  const LinearTask task;
  LearnedModelOptions options;
  options.interval_limit = {0.001, 0.01};  // tight: exact data has intervals of ~0
  std::unique_ptr<LearnedModel> model = FilledLinearModel(task, options, 600);
  std::mt19937_64 rng(11);
  std::vector<ModelLeadIn> lead_ins;
  std::vector<double> target(2);
  for (int trial = 0; trial < 20; ++trial) {
    // Targets reachable from inside the sampled box.
    SampleUniformState(task.state_space(), rng, absl::MakeSpan(target));
    target[0] *= 0.5;
    target[1] *= 0.5;
    ASSERT_TRUE(model->LeadIns(target, &lead_ins).ok());
    ASSERT_EQ(lead_ins.size(), 3u);
    for (int a = 0; a < 3; ++a) {
      const ModelLeadIn& lead_in = lead_ins[a];
      EXPECT_EQ(lead_in.action, a);
      ASSERT_TRUE(lead_in.accepted) << "target " << trial << " action " << a;
      const Eigen::Vector2d expected =
          task.a().inverse() * (Eigen::Vector2d(target[0], target[1]) - task.b() * (a - 1.0));
      EXPECT_NEAR(lead_in.state[0], expected[0], 1e-8);
      EXPECT_NEAR(lead_in.state[1], expected[1], 1e-8);
      // The reward is the forward model's, which is exact for a linear reward.
      EXPECT_NEAR(lead_in.reward, task.Reward(lead_in.state, a, target), 1e-8);
    }
  }
}

TEST(LearnedModelTest, ForwardAnswerOfALinearSystem) {
  const LinearTask task;
  LearnedModelOptions options;
  options.interval_limit = {0.001, 0.01};
  std::unique_ptr<LearnedModel> model = FilledLinearModel(task, options, 600);
  const std::vector<double> s = {0.3, -0.2};
  std::vector<double> next(2);
  for (int a = 0; a < 3; ++a) {
    const ModelAnswer answer = *model->Predict(s, a, absl::MakeSpan(next));
    ASSERT_TRUE(answer.accepted);
    const Eigen::Vector2d expected = task.Next({s[0], s[1]}, a);
    EXPECT_NEAR(next[0], expected[0], 1e-8);
    EXPECT_NEAR(next[1], expected[1], 1e-8);
    EXPECT_NEAR(answer.reward, task.Reward(s, a, next), 1e-8);
    EXPECT_FALSE(answer.terminal);
  }
}

TEST(LearnedModelTest, DeclinesBelowKSamplesAndOverTheLimit) {
  const LinearTask task;
  LearnedModelOptions options;
  std::unique_ptr<LearnedModel> model = FilledLinearModel(task, options, 4);
  std::vector<double> next(2);
  const std::vector<double> s = {0.1, 0.1};
  EXPECT_FALSE(model->Predict(s, 1, absl::MakeSpan(next))->accepted);
  // Noisy data under a zero limit: every answer is declined, lead-ins too.
  options.interval_limit = {0.0, 0.0};
  std::unique_ptr<LearnedModel> strict = *LearnedModel::Create(task, options);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<double> state(2);
  for (int i = 0; i < 300; ++i) {
    SampleUniformState(task.state_space(), rng, absl::MakeSpan(state));
    const Eigen::Vector2d n = task.Next({state[0], state[1]}, i % 3);
    const std::vector<double> ns = {n[0] + noise(rng), n[1] + noise(rng)};
    ASSERT_TRUE(strict->Observe(state, i % 3, 0.0, ns, false).ok());
  }
  EXPECT_FALSE(strict->Predict(s, 1, absl::MakeSpan(next))->accepted);
  std::vector<ModelLeadIn> lead_ins;
  ASSERT_TRUE(strict->LeadIns(s, &lead_ins).ok());
  for (const ModelLeadIn& lead_in : lead_ins) EXPECT_FALSE(lead_in.accepted);
}

TEST(LearnedModelTest, RejectsBadArguments) {
  const LinearTask task;
  LearnedModelOptions options;
  options.interval_limit = {0.1};
  EXPECT_FALSE(LearnedModel::Create(task, options).ok());
  options.interval_limit = {0.1, -1.0};
  EXPECT_FALSE(LearnedModel::Create(task, options).ok());
  options.interval_limit.clear();
  std::unique_ptr<LearnedModel> model = *LearnedModel::Create(task, options);
  const std::vector<double> s = {0.0, 0.0};
  EXPECT_FALSE(model->Observe(s, 3, 0.0, s, false).ok());
  std::vector<double> next(2);
  EXPECT_FALSE(model->Predict(s, -1, absl::MakeSpan(next)).ok());
  const std::vector<double> bad = {0.0, std::nan("")};
  EXPECT_FALSE(model->Predict(bad, 0, absl::MakeSpan(next)).ok());
  options.lead_ins = false;
  std::unique_ptr<LearnedModel> forward_only = *LearnedModel::Create(task, options);
  std::vector<ModelLeadIn> lead_ins;
  const absl::Status s_lead_ins = forward_only->LeadIns(s, &lead_ins);
  EXPECT_EQ(s_lead_ins.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s_lead_ins.message(), ::testing::HasSubstr("LearnedModel::LeadIns"));
}

// The pendulum's theta is periodic: transitions across theta = +-pi are predicted across the
// seam, in [-pi, pi), close to the simulator; known_reward gives the task's reward exactly.
TEST(LearnedModelTest, PendulumAngleWrapsAcrossTheSeam) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  LearnedModelOptions options;
  options.known_reward = true;
  std::unique_ptr<LearnedModel> model = *LearnedModel::Create(task, options);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> near_seam(-0.3, 0.3);
  std::uniform_real_distribution<double> omega(-5.0, 5.0);
  std::vector<double> s(2), next(2);
  for (int i = 0; i < 3000; ++i) {
    s = {WrapAngle(M_PI + near_seam(rng)), omega(rng)};
    const int a = i % 3;
    ASSERT_TRUE(dynamics.Step(s, task.action(a), absl::MakeSpan(next)).ok());
    ASSERT_TRUE(model->Observe(s, a, task.Reward(s, a, next), next, false).ok());
  }
  std::vector<double> expected(2);
  int crossing = 0;
  for (int i = 0; i < 50; ++i) {
    s = {WrapAngle(M_PI + near_seam(rng) * 0.5), omega(rng) * 0.8};
    const int a = i % 3;
    ASSERT_TRUE(dynamics.Step(s, task.action(a), absl::MakeSpan(expected)).ok());
    const ModelAnswer answer = *model->Predict(s, a, absl::MakeSpan(next));
    ASSERT_TRUE(answer.accepted);
    EXPECT_GE(next[0], -M_PI);
    EXPECT_LT(next[0], M_PI);
    EXPECT_NEAR(WrapAngle(next[0] - expected[0]), 0.0, 0.01) << "at " << s[0] << ", " << s[1];
    EXPECT_NEAR(next[1], expected[1], 0.1);
    EXPECT_EQ(answer.reward, task.Reward(s, a, next));
    crossing += (s[0] > 0.0) != (expected[0] > 0.0);
  }
  EXPECT_GT(crossing, 5);  // the check did exercise the seam
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

template <typename A, typename B>
bool SameBits(const A& a, const B& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!SameBits(a[i], b[i])) return false;
  }
  return true;
}

// Pendulum transitions on a coarse grid of states (exact distance ties between neighbours),
// with exact repeats of earlier transitions mixed in, some of them of transitions evicted by
// then when the model has a capacity.
std::vector<std::tuple<std::vector<double>, int, double, std::vector<double>>>
PendulumTransitionsWithRepeats(const PendulumTask& task, int n) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  std::mt19937_64 rng(17);
  std::uniform_int_distribution<int> theta(-62, 62);
  std::uniform_int_distribution<int> omega(-40, 40);
  std::vector<std::tuple<std::vector<double>, int, double, std::vector<double>>> out;
  for (int i = 0; i < n; ++i) {
    if (i > 10 && i % 7 == 0) {
      std::uniform_int_distribution<int> earlier(0, i - 1);
      out.push_back(out[earlier(rng)]);
      continue;
    }
    std::vector<double> s = {WrapAngle(0.05 * theta(rng)), 0.25 * omega(rng)};
    const int a = static_cast<int>(rng() % 3);
    std::vector<double> next(2);
    EXPECT_TRUE(dynamics.Step(s, task.action(a), absl::MakeSpan(next)).ok());
    out.emplace_back(s, a, task.Reward(s, a, next), next);
  }
  return out;
}

// While `bulk` defers its indexing, its answers (by scans) are those of `online` already.
void ExpectTheAnswersOfADeferredModel(const PendulumTask& task, LearnedModel& online,
                                      LearnedModel& bulk, std::mt19937_64& rng) {
  std::vector<double> got(2), want(2), q(2);
  for (int i = 0; i < 20; ++i) {
    SampleUniformState(task.state_space(), rng, absl::MakeSpan(q));
    const ModelAnswer w = *online.Predict(q, i % 3, absl::MakeSpan(want));
    const ModelAnswer g = *bulk.Predict(q, i % 3, absl::MakeSpan(got));
    EXPECT_EQ(g.accepted, w.accepted);
    if (w.accepted) {
      EXPECT_TRUE(SameBits(got, want));
    }
  }
}

// Indexed, `bulk` holds the memory of `online` (of `observed` transitions, `capacity` at most):
// the same repeats skipped, the same ids and values, in the tree the capacity calls for.
void ExpectTheSameMemory(LearnedModel& online, LearnedModel& bulk, size_t capacity,
                         size_t observed) {
  EXPECT_GT(online.repeats(), 500);
  EXPECT_EQ(bulk.repeats(), online.repeats());
  ASSERT_EQ(bulk.size(), online.size());
  EXPECT_EQ(online.size(), capacity > 0 ? capacity : observed - online.repeats());
  std::vector<SampleId> online_ids, bulk_ids;
  online.transitions().forward_memory().ForEach(
      [&](SampleId id, absl::Span<const double>, absl::Span<const double>) {
        online_ids.push_back(id);
      });
  bulk.transitions().forward_memory().ForEach(
      [&](SampleId id, absl::Span<const double> x, absl::Span<const double> y) {
        bulk_ids.push_back(id);
        EXPECT_TRUE(SameBits(x, online.transitions().forward_memory().input(id)));
        EXPECT_TRUE(SameBits(y, online.transitions().forward_memory().output(id)));
      });
  EXPECT_EQ(bulk_ids, online_ids);
  // Without a capacity one main tree; at capacity the dynamic tree (Memory::IndexDeferred).
  const KdTreeStats stats = bulk.transitions().forward_memory().index_stats();
  EXPECT_EQ(capacity > 0 ? stats.dynamic_size : stats.main_size, bulk.size());
}

// 3000 queries (a third at stored states, where distances tie on the grid; a third near the
// angle's seam): `bulk` answers them and their lead-ins bit for bit as `online`, over 300
// accepted answers of each kind.
template <typename Transitions>
void ExpectTheSameAnswersAndLeadIns(const PendulumTask& task, LearnedModel& online,
                                    LearnedModel& bulk, const Transitions& transitions,
                                    std::mt19937_64& rng) {
  std::vector<double> got(2), want(2), q(2);
  std::vector<ModelLeadIn> got_in, want_in;
  int accepted = 0, lead_ins = 0;
  for (int i = 0; i < 3000; ++i) {
    if (i % 3 == 0) {  // a stored state: exact distance ties on the grid
      const auto& t = transitions[rng() % transitions.size()];
      q = std::get<0>(t);
    } else {
      SampleUniformState(task.state_space(), rng, absl::MakeSpan(q));
      if (i % 3 == 1) q[0] = WrapAngle(M_PI + 0.2 * (q[0] / M_PI));  // near the seam
    }
    const int a = i % 3;
    const ModelAnswer w = *online.Predict(q, a, absl::MakeSpan(want));
    const ModelAnswer g = *bulk.Predict(q, a, absl::MakeSpan(got));
    ASSERT_EQ(g.accepted, w.accepted) << "query " << i;
    if (w.accepted) {
      ++accepted;
      EXPECT_TRUE(SameBits(got, want)) << "query " << i;
      EXPECT_TRUE(SameBits(g.reward, w.reward)) << "query " << i;
      EXPECT_EQ(g.terminal, w.terminal);
    }
    ASSERT_TRUE(online.LeadIns(q, &want_in).ok());
    ASSERT_TRUE(bulk.LeadIns(q, &got_in).ok());
    ASSERT_EQ(got_in.size(), want_in.size());
    for (size_t j = 0; j < want_in.size(); ++j) {
      EXPECT_EQ(got_in[j].action, want_in[j].action);
      ASSERT_EQ(got_in[j].accepted, want_in[j].accepted) << "query " << i << " action " << j;
      lead_ins += want_in[j].accepted;
      EXPECT_TRUE(SameBits(got_in[j].reward, want_in[j].reward));
      EXPECT_TRUE(SameBits(got_in[j].state, want_in[j].state));
    }
  }
  EXPECT_GT(accepted, 300);  // the comparison covered accepted answers of both kinds
  EXPECT_GT(lead_ins, 300);
}

// The bulk path (DeferIndexing, Observe each, IndexDeferred) gives the model that Observe alone
// gives: the same ids and values, the same repeats skipped, and bit for bit the same forward
// answers and lead-ins, across the periodic angle's seam, with and without a capacity.
TEST(LearnedModelTest, DeferredIndexingAnswersAsObserve) {
  const PendulumTask task = *PendulumTask::Create();
  const auto transitions = PendulumTransitionsWithRepeats(task, 8000);
  for (size_t capacity : {size_t{0}, size_t{2500}}) {
    SCOPED_TRACE(capacity);
    LearnedModelOptions options;
    options.capacity = capacity;
    options.interval_limit = {0.3, 3.0};
    std::unique_ptr<LearnedModel> online = *LearnedModel::Create(task, options);
    std::unique_ptr<LearnedModel> bulk = *LearnedModel::Create(task, options);
    bulk->DeferIndexing();
    for (const auto& [s, a, r, next] : transitions) {
      ASSERT_TRUE(online->Observe(s, a, r, next, false).ok());
      ASSERT_TRUE(bulk->Observe(s, a, r, next, false).ok());
    }
    std::mt19937_64 rng(capacity + 3);
    ExpectTheAnswersOfADeferredModel(task, *online, *bulk, rng);
    bulk->IndexDeferred();
    ASSERT_NO_FATAL_FAILURE(ExpectTheSameMemory(*online, *bulk, capacity, transitions.size()));
    ExpectTheSameAnswersAndLeadIns(task, *online, *bulk, transitions, rng);
  }
}

// The exact-repeat rule: a transition stored bit for bit (0.0 and -0.0 equal) is skipped and
// counted; one differing in any value or only in the action index is stored; one whose copy
// was evicted is stored again.
TEST(LearnedModelTest, ExactRepeatsAreSkipped) {
  class TwinActions final : public Task {  // actions 0 and 1 have the same input vector
   public:
    TwinActions() : Task(StateSpace{{-1.0}, {1.0}, {}}, {{1.0}, {1.0}, {-1.0}}, 10) {}
    void Start(std::mt19937_64&, absl::Span<double> s) const override { s[0] = 0.0; }
    double Reward(absl::Span<const double>, int, absl::Span<const double>) const override {
      return 0.0;
    }
    bool IsTerminal(absl::Span<const double>) const override { return false; }
  };
  const TwinActions task;
  LearnedModelOptions options;
  options.capacity = 4;
  std::unique_ptr<LearnedModel> model = *LearnedModel::Create(task, options);
  auto observe = [&](double s, int a, double r, double next) {
    ASSERT_TRUE(model->Observe({s}, a, r, {next}, false).ok());
  };
  observe(0.0, 0, 1.0, 0.5);
  observe(-0.0, 0, 1.0, 0.5);  // equal values
  EXPECT_EQ(model->repeats(), 1);
  EXPECT_EQ(model->size(), 1u);
  observe(0.0, 1, 1.0, 0.5);  // the twin action: another transition
  observe(0.0, 0, 1.0, std::nextafter(0.5, 1.0));
  observe(0.0, 0, std::nextafter(1.0, 2.0), 0.5);
  EXPECT_EQ(model->size(), 4u);
  EXPECT_EQ(model->repeats(), 1);
  observe(0.0, 2, 1.0, 0.5);  // evicts the first
  observe(0.0, 1, 1.0, 0.5);  // still stored: a repeat
  EXPECT_EQ(model->repeats(), 2);
  observe(0.0, 0, 1.0, 0.5);  // evicted before: stored again
  EXPECT_EQ(model->repeats(), 2);
  EXPECT_EQ(model->size(), 4u);
  EXPECT_EQ(model->transitions().forward_memory().next_id(), 6u);
  EXPECT_FALSE(model->Observe({0.0, 0.0}, 0, 1.0, {}, false).ok());  // wrong lengths
}

}  // namespace
}  // namespace dynamem
