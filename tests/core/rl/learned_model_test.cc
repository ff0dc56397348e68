#include "core/rl/learned_model.h"

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include "Eigen/Dense"
#include "core/sim/pendulum.h"
#include "core/util/angle.h"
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

}  // namespace
}  // namespace dynamem
