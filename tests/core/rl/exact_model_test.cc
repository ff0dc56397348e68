#include "core/rl/exact_model.h"

#include <cmath>
#include <random>
#include <vector>

#include "core/sim/pendulum.h"
#include "core/sim/two_link_task.h"
#include "core/util/angle.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

class ExactModelTest : public ::testing::Test {
 protected:
  ExactModelTest()
      : dynamics_(*PendulumDynamics::Create()),
        task_(*PendulumTask::Create()),
        model_(*ExactModel::Create(dynamics_, task_)) {}

  PendulumDynamics dynamics_;
  PendulumTask task_;
  ExactModel model_;
};

TEST_F(ExactModelTest, PredictIsTheSimulatorAndTheTask) {
  std::mt19937_64 rng(4);
  for (int i = 0; i < 100; ++i) {
    std::vector<double> s(2), predicted(2), expected(2);
    SampleUniformState(task_.state_space(), rng, absl::MakeSpan(s));
    const int a = i % 3;
    absl::StatusOr<ModelAnswer> answer = model_.Predict(s, a, absl::MakeSpan(predicted));
    ASSERT_TRUE(answer.ok()) << answer.status();
    ASSERT_TRUE(dynamics_.Step(s, task_.action(a), absl::MakeSpan(expected)).ok());
    EXPECT_TRUE(answer->accepted);
    EXPECT_EQ(predicted, expected);
    EXPECT_EQ(answer->reward, task_.Reward(s, a, expected));
    EXPECT_EQ(answer->terminal, task_.IsTerminal(expected));
  }
  // At rest upright with 0 V the pendulum stays in the goal.
  std::vector<double> next(2);
  absl::StatusOr<ModelAnswer> goal =
      model_.Predict(std::vector<double>{0.0, 0.0}, 1, absl::MakeSpan(next));
  ASSERT_TRUE(goal.ok());
  EXPECT_TRUE(goal->terminal);
}

TEST_F(ExactModelTest, LeadInsLeadToTheTarget) {
  std::mt19937_64 rng(6);
  std::vector<ModelLeadIn> lead_ins;
  for (int i = 0; i < 50; ++i) {
    std::vector<double> target = {std::uniform_real_distribution<double>(-M_PI, M_PI)(rng),
                                  std::uniform_real_distribution<double>(-15.0, 15.0)(rng)};
    ASSERT_TRUE(model_.LeadIns(target, &lead_ins).ok());
    ASSERT_EQ(lead_ins.size(), 3u);
    for (int a = 0; a < 3; ++a) {
      const ModelLeadIn& lead_in = lead_ins[a];
      EXPECT_EQ(lead_in.action, a);
      EXPECT_TRUE(lead_in.accepted);
      std::vector<double> reached(2);
      ASSERT_TRUE(dynamics_.Step(lead_in.state, task_.action(a), absl::MakeSpan(reached)).ok());
      EXPECT_NEAR(WrapAngle(reached[0] - target[0]), 0.0, 1e-6);
      EXPECT_NEAR(reached[1], target[1], 1e-6);
      EXPECT_EQ(lead_in.reward, task_.Reward(lead_in.state, a, target));
    }
  }
}

// Beyond what a step clipped at omega = 10 pi reaches, running backwards invents a predecessor
// (omega pinned at the limit) whose forward step misses the target: declined.
TEST_F(ExactModelTest, LeadInsThatNoStateLeadsToAreDeclined) {
  std::vector<ModelLeadIn> lead_ins;
  const std::vector<double> target = {0.042, 29.935};
  ASSERT_TRUE(model_.LeadIns(target, &lead_ins).ok());
  const ModelLeadIn& coasting = lead_ins[1];  // u = 0
  EXPECT_NEAR(coasting.state[1], 10 * M_PI, 1e-9);
  EXPECT_FALSE(coasting.accepted);
  std::vector<double> reached(2);
  ASSERT_TRUE(dynamics_.Step(coasting.state, task_.action(1), absl::MakeSpan(reached)).ok());
  EXPECT_GT(std::fabs(reached[1] - target[1]), 1.0);
}

TEST_F(ExactModelTest, ArgumentsAreChecked) {
  std::vector<double> next(2);
  EXPECT_EQ(model_.Predict(std::vector<double>{0.0, 0.0}, 3, absl::MakeSpan(next)).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(model_.Predict(std::vector<double>{0.0}, 0, absl::MakeSpan(next)).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(
      model_.Observe(std::vector<double>{0.0, 0.0}, 0, -1.0, std::vector<double>{0.1, 0.0}, false)
          .ok());
  EXPECT_EQ(
      model_.Observe(std::vector<double>{0.0, NAN}, 0, -1.0, std::vector<double>{0.1, 0.0}, false)
          .code(),
      absl::StatusCode::kInvalidArgument);
  std::vector<ModelLeadIn> lead_ins;
  EXPECT_EQ(model_.LeadIns(std::vector<double>{0.0}, &lead_ins).code(),
            absl::StatusCode::kInvalidArgument);
  // A pendulum's dynamics with the two-link task: dimensions differ.
  const TwoLinkTask arm_task = *TwoLinkTask::Create();
  EXPECT_EQ(ExactModel::Create(dynamics_, arm_task).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// x' = 0.5 x + 2 u over one dimension, with no inverse: the exact model still predicts, and says
// UNIMPLEMENTED for lead-ins.
class LinearDynamics final : public Dynamics {
 public:
  int state_dim() const override { return 1; }
  int action_dim() const override { return 1; }
  double sample_time() const override { return 1.0; }
  absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                    absl::Span<double> next_state) const override {
    next_state[0] = 0.5 * state[0] + 2.0 * action[0];
    return absl::OkStatus();
  }
};

// Actions {-1, 1}; reward -x'^2; goal |x| < 0.1; 10 steps.
class LinearTask final : public Task {
 public:
  LinearTask() : Task(Space(), {{-1.0}, {1.0}}, 10) {}
  void Start(std::mt19937_64& rng, absl::Span<double> state) const override { state[0] = 4.0; }
  double Reward(absl::Span<const double> state, int action,
                absl::Span<const double> next_state) const override {
    return -next_state[0] * next_state[0];
  }
  bool IsTerminal(absl::Span<const double> state) const override {
    return std::fabs(state[0]) < 0.1;
  }

 private:
  static StateSpace Space() {
    StateSpace space;
    space.lower = {-10.0};
    space.upper = {10.0};
    return space;
  }
};

TEST(ExactModelLinearTest, PredictsAKnownLinearSystemWithoutLeadIns) {
  const LinearDynamics dynamics;
  const LinearTask task;
  const ExactModel model = *ExactModel::Create(dynamics, task);
  std::vector<double> next(1);
  absl::StatusOr<ModelAnswer> answer =
      model.Predict(std::vector<double>{3.0}, 0, absl::MakeSpan(next));
  ASSERT_TRUE(answer.ok());
  EXPECT_EQ(next[0], -0.5);  // 0.5 * 3 + 2 * (-1)
  EXPECT_EQ(answer->reward, -0.25);
  EXPECT_FALSE(answer->terminal);
  answer = model.Predict(std::vector<double>{-3.9}, 1, absl::MakeSpan(next));
  ASSERT_TRUE(answer.ok());
  EXPECT_NEAR(next[0], 0.05, 1e-15);
  EXPECT_TRUE(answer->terminal);
  std::vector<ModelLeadIn> lead_ins;
  EXPECT_EQ(model.LeadIns(std::vector<double>{1.0}, &lead_ins).code(),
            absl::StatusCode::kUnimplemented);
}

}  // namespace
}  // namespace dynamem
