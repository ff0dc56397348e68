// Fuzzy Q-iteration: the multilinear grid against linear functions and the periodic seam, the
// fixed point on 1-D chains against closed forms, and the DCSC pendulum swung up by the greedy
// policy of Q-iteration with the exact model and with the LLR model.
#include "core/rl/q_iteration.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <random>
#include <vector>

#include "core/rl/exact_model.h"
#include "core/rl/learned_model.h"
#include "core/sim/pendulum.h"
#include "core/util/angle.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

std::vector<double> Interpolate(const FuzzyGrid& grid, absl::Span<const double> x,
                                std::vector<int>* indices) {
  indices->resize(grid.num_corners());
  std::vector<double> weights(grid.num_corners());
  grid.Weights(x, absl::MakeSpan(*indices), absl::MakeSpan(weights));
  return weights;
}

TEST(FuzzyGridTest, WeightsSumToOneAndReproduceLinearFunctions) {
  StateSpace space;
  space.lower = {-1.0, 0.0, 2.0};
  space.upper = {1.0, 5.0, 3.0};
  const FuzzyGrid grid = *FuzzyGrid::Create(space, {5, 7, 3});
  ASSERT_EQ(grid.num_points(), 105);
  ASSERT_EQ(grid.num_corners(), 8);
  auto f = [](absl::Span<const double> x) { return 0.5 - 2.0 * x[0] + 0.3 * x[1] + 4.0 * x[2]; };
  std::vector<double> values(grid.num_points()), p(3);
  for (int i = 0; i < grid.num_points(); ++i) {
    grid.Point(i, absl::MakeSpan(p));
    values[i] = f(p);
  }
  std::mt19937_64 rng(3);
  std::vector<int> indices;
  std::vector<double> x(3);
  for (int trial = 0; trial < 1000; ++trial) {
    SampleUniformState(space, rng, absl::MakeSpan(x));
    const std::vector<double> w = Interpolate(grid, x, &indices);
    double sum = 0.0, value = 0.0;
    for (int c = 0; c < grid.num_corners(); ++c) {
      EXPECT_GE(w[c], 0.0);
      sum += w[c];
      value += w[c] * values[indices[c]];
    }
    EXPECT_NEAR(sum, 1.0, 1e-12);
    EXPECT_NEAR(value, f(x), 1e-12);
  }
  // At a grid point the point itself has membership 1.
  grid.Point(37, absl::MakeSpan(p));
  const std::vector<double> w = Interpolate(grid, p, &indices);
  double at_point = 0.0;
  for (int c = 0; c < grid.num_corners(); ++c) at_point += indices[c] == 37 ? w[c] : 0.0;
  EXPECT_NEAR(at_point, 1.0, 1e-12);
  // Outside the box a closed dimension is clamped to its face.
  const std::vector<double> outside = {-3.0, 9.0, 2.5};
  const std::vector<double> face = {-1.0, 5.0, 2.5};
  double v_outside = 0.0;
  const std::vector<double> wo = Interpolate(grid, outside, &indices);
  for (int c = 0; c < grid.num_corners(); ++c) v_outside += wo[c] * values[indices[c]];
  EXPECT_NEAR(v_outside, f(face), 1e-12);
}

TEST(FuzzyGridTest, PeriodicDimensionWrapsAcrossTheSeam) {
  StateSpace space;
  space.lower = {-M_PI, -1.0};
  space.upper = {M_PI, 1.0};
  space.periodic = {true, false};
  const int n = 8;
  const FuzzyGrid grid = *FuzzyGrid::Create(space, {n, 3});
  const double step = 2.0 * M_PI / n;
  std::vector<double> p(2);
  grid.Point(n - 1, absl::MakeSpan(p));
  EXPECT_NEAR(p[0], M_PI - step, 1e-12);  // no point at +pi: it is -pi
  std::vector<int> indices;
  // A quarter step below +pi lies between the last point (index n - 1 at omega = -1) and the
  // first (index 0), a quarter step from -pi: membership 1/4 and 3/4.
  for (double theta : {M_PI - 0.25 * step, -M_PI - 0.25 * step, 3.0 * M_PI - 0.25 * step}) {
    const std::vector<double> x = {theta, -1.0};
    const std::vector<double> w = Interpolate(grid, x, &indices);
    double w_last = 0.0, w_first = 0.0, sum = 0.0;
    for (int c = 0; c < grid.num_corners(); ++c) {
      sum += w[c];
      if (indices[c] == n - 1) w_last += w[c];
      if (indices[c] == 0) w_first += w[c];
    }
    EXPECT_NEAR(w_last, 0.25, 1e-12) << theta;
    EXPECT_NEAR(w_first, 0.75, 1e-12) << theta;
    EXPECT_NEAR(sum, 1.0, 1e-12);
  }
}

TEST(FuzzyGridTest, CreateNamesTheField) {
  StateSpace space;
  space.lower = {0.0, 0.0};
  space.upper = {1.0, 1.0};
  EXPECT_NE(FuzzyGrid::Create(space, {3}).status().message().find("points_per_dim"),
            absl::string_view::npos);
  EXPECT_NE(FuzzyGrid::Create(space, {3, 1}).status().message().find("points_per_dim[1]"),
            absl::string_view::npos);
}

// A 1-D chain on [0, 1]: x' = clamp(x + u), reward -1 per step, the goal x = 1 terminal.
class ChainDynamics final : public Dynamics {
 public:
  int state_dim() const override { return 1; }
  int action_dim() const override { return 1; }
  double sample_time() const override { return 1.0; }
  absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                    absl::Span<double> next_state) const override {
    next_state[0] = std::clamp(state[0] + action[0], 0.0, 1.0);
    return absl::OkStatus();
  }
};

class ChainTask final : public Task {
 public:
  explicit ChainTask(std::vector<std::vector<double>> moves)
      : Task(StateSpace{{0.0}, {1.0}, {}}, moves, 50) {}
  void Start(std::mt19937_64&, absl::Span<double> state) const override { state[0] = 0.0; }
  double Reward(absl::Span<const double>, int, absl::Span<const double>) const override {
    return -1.0;
  }
  bool IsTerminal(absl::Span<const double> state) const override { return state[0] >= 1.0; }
};

constexpr int kChainPoints = 11;  // step h = 0.1
constexpr double kGamma = 0.9;

QIterationOptions ChainOptions() {
  QIterationOptions options;
  options.points_per_dim = {kChainPoints};
  options.gamma = kGamma;
  options.tolerance = 1e-12;
  return options;
}

// Moves of exactly one grid step: fuzzy Q-iteration is exact Q-iteration on the chain, and
// Q*(x_i, right) = V*(x_i) = -(1 - gamma^m) / (1 - gamma) with m = 10 - i steps to the goal,
// Q*(x_i, left) = -1 + gamma V*(x_{max(i-1, 0)}).
TEST(QIterationTest, ConvergesToTheClosedFormOnAnExactChain) {
  const ChainDynamics dynamics;
  const ChainTask task({{-0.1}, {0.1}});
  const ExactModel model = *ExactModel::Create(dynamics, task);
  QIteration qi = *QIteration::Create(task, model, ChainOptions());
  const QIterationStats stats = qi.Run();
  EXPECT_TRUE(stats.converged);
  EXPECT_EQ(stats.terminal_points, 1);
  EXPECT_EQ(stats.terminal_transitions, 1);  // x_9 --right--> 1
  EXPECT_EQ(stats.rejected, 0);
  auto v = [](int i) { return -(1.0 - std::pow(kGamma, 10 - i)) / (1.0 - kGamma); };
  for (int i = 0; i < kChainPoints - 1; ++i) {
    EXPECT_NEAR(qi.q().theta(i, 1), v(i), 1e-9) << i;
    EXPECT_NEAR(qi.q().theta(i, 0), -1.0 + kGamma * v(std::max(i - 1, 0)), 1e-9) << i;
    const std::vector<double> x = {0.1 * i};
    EXPECT_EQ(qi.q().Greedy(x), 1);
  }
  EXPECT_EQ(qi.q().theta(kChainPoints - 1, 0), 0.0);  // the goal's value
}

// Right moves of 1.5 grid steps land midway between two grid points, so the interpolated fixed
// point is V_10 = 0, V_9 = -1 (x_9 + 0.15 is clamped into the goal), and for i <= 8
// V_i = -1 + gamma (V_{i+1} + V_{i+2}) / 2, the left move (one step) never being greedy.
TEST(QIterationTest, ConvergesToTheInterpolatedFixedPointOnAHalfStepChain) {
  const ChainDynamics dynamics;
  const ChainTask task({{-0.1}, {0.15}});
  const ExactModel model = *ExactModel::Create(dynamics, task);
  QIteration qi = *QIteration::Create(task, model, ChainOptions());
  ASSERT_TRUE(qi.Run().converged);
  std::vector<double> v(kChainPoints, 0.0);
  v[9] = -1.0;
  for (int i = 8; i >= 0; --i) v[i] = -1.0 + kGamma * 0.5 * (v[i + 1] + v[i + 2]);
  for (int i = 0; i < kChainPoints - 1; ++i) {
    EXPECT_NEAR(qi.q().theta(i, 1), v[i], 1e-9) << i;
    EXPECT_NEAR(qi.q().theta(i, 0), -1.0 + kGamma * v[std::max(i - 1, 0)], 1e-9) << i;
  }
  // Between grid points Q is the interpolation of the parameters.
  std::vector<double> values(2);
  const std::vector<double> x = {0.33};
  qi.q().Values(x, absl::MakeSpan(values));
  EXPECT_NEAR(values[1], 0.7 * v[3] + 0.3 * v[4], 1e-9);
}

// A synchronous sweep from theta_0 = 0 gives every pair its reward: Algorithm 1's Q_1.
TEST(QIterationTest, OneSweepIsTheSynchronousBellmanBackup) {
  const ChainDynamics dynamics;
  const ChainTask task({{-0.1}, {0.1}});
  const ExactModel model = *ExactModel::Create(dynamics, task);
  QIteration qi = *QIteration::Create(task, model, ChainOptions());
  EXPECT_DOUBLE_EQ(qi.Sweep(), 1.0);
  for (int i = 0; i < kChainPoints - 1; ++i) EXPECT_EQ(qi.q().theta(i, 0), -1.0);
  qi.Sweep();
  EXPECT_DOUBLE_EQ(qi.q().theta(5, 0), -1.0 - kGamma);
  EXPECT_DOUBLE_EQ(qi.q().theta(9, 1), -1.0);  // terminal transition: no bootstrap
  EXPECT_EQ(qi.stats().sweeps, 2);
}

// A model that declines every answer of action 0.
class DecliningModel final : public Model {
 public:
  explicit DecliningModel(const Model& inner) : inner_(&inner) {}
  absl::Status Observe(absl::Span<const double>, int, double, absl::Span<const double>,
                       Termination) override {
    return absl::OkStatus();
  }
  absl::StatusOr<ModelAnswer> Predict(absl::Span<const double> state, int action,
                                      absl::Span<double> next_state) const override {
    if (action == 0) return ModelAnswer{};
    return inner_->Predict(state, action, next_state);
  }
  absl::Status LeadIns(absl::Span<const double>, std::vector<ModelLeadIn>*) const override {
    return absl::UnimplementedError("DecliningModel");
  }

 private:
  const Model* inner_;
};

TEST(QIterationTest, DeclinedPairsKeepTheInitialValueAndAreCounted) {
  const ChainDynamics dynamics;
  const ChainTask task({{-0.1}, {0.1}});
  const ExactModel exact = *ExactModel::Create(dynamics, task);
  const DecliningModel model(exact);
  QIterationOptions options = ChainOptions();
  options.initial_value = -100.0;
  QIteration qi = *QIteration::Create(task, model, options);
  const QIterationStats stats = qi.Run();
  EXPECT_EQ(stats.rejected, kChainPoints - 1);
  for (int i = 0; i < kChainPoints - 1; ++i) {
    EXPECT_EQ(qi.q().theta(i, 0), -100.0);
    EXPECT_NEAR(qi.q().theta(i, 1), -(1.0 - std::pow(kGamma, 10 - i)) / (1.0 - kGamma), 1e-9);
  }
}

TEST(QIterationTest, OptionsValidateNamesTheField) {
  QIterationOptions options;
  EXPECT_NE(options.Validate(2).message().find("points_per_dim"), absl::string_view::npos);
  options.points_per_dim = {5, 5};
  EXPECT_TRUE(options.Validate(2).ok());
  options.gamma = 1.0;
  EXPECT_NE(options.Validate(2).message().find("gamma"), absl::string_view::npos);
  options.gamma = 0.9;
  options.tolerance = 0.0;
  EXPECT_NE(options.Validate(2).message().find("tolerance"), absl::string_view::npos);
  options.tolerance = 1e-3;
  options.max_sweeps = 0;
  EXPECT_NE(options.Validate(2).message().find("max_sweeps"), absl::string_view::npos);
  EvaluationOptions evaluation;
  evaluation.dims = {0, 0};
  EXPECT_NE(evaluation.Validate(2).message().find("dims"), absl::string_view::npos);
  evaluation.dims = {2};
  EXPECT_NE(evaluation.Validate(2).message().find("dims[0]"), absl::string_view::npos);
}

TEST(EvaluationTest, StartStatesAreCellCentresOfTheChosenDimensions) {
  StateSpace space;
  space.lower = {-M_PI, -2.0, -1.0};
  space.upper = {M_PI, 2.0, 3.0};
  space.periodic = {true, false, false};
  EvaluationOptions options;
  options.dims = {0, 2};
  const std::vector<std::vector<double>> starts = *EvenStartStates(space, options);
  ASSERT_EQ(starts.size(), 100u);
  EXPECT_NEAR(starts[0][0], -0.9 * M_PI, 1e-12);
  EXPECT_NEAR(starts[9][0], 0.9 * M_PI, 1e-12);
  EXPECT_NEAR(starts[0][2], -0.8, 1e-12);
  EXPECT_NEAR(starts[99][2], 2.8, 1e-12);
  for (const std::vector<double>& s : starts) EXPECT_EQ(s[1], 0.0);
}

// The chain's J has a closed form: from x = 0.05 + 0.1 j (j = 0..9), always moving right one
// grid step reaches the goal after 10 - j steps.
TEST(EvaluationTest, DiscountedReturnMatchesTheChainsClosedForm) {
  const ChainDynamics dynamics;
  const ChainTask task({{-0.1}, {0.1}});
  EvaluationOptions options;
  options.dims = {0};
  options.gamma = kGamma;
  const Evaluation eval = *EvaluatePolicy(
      dynamics, task, [](absl::Span<const double>) { return 1; }, options);
  double expected = 0.0;
  for (int j = 0; j < 10; ++j) expected -= (1.0 - std::pow(kGamma, 10 - j)) / (1.0 - kGamma);
  EXPECT_EQ(eval.num_starts, 10);
  EXPECT_EQ(eval.reached_terminal, 10);
  EXPECT_NEAR(eval.j, expected / 10.0, 1e-12);
  EXPECT_FALSE(EvaluatePolicy(
                   dynamics, task, [](absl::Span<const double>) { return 2; }, options)
                   .ok());
}

// --- The DCSC pendulum ---------------------------------------------------------------------

constexpr int kGridPoints = 41;

QIterationOptions PendulumOptions() {
  QIterationOptions options;
  options.points_per_dim = {kGridPoints, kGridPoints};
  options.tolerance = 1e-4;
  return options;
}

// Steps of the greedy policy from `start` until the goal; -1 when not reached in max_steps.
int StepsToGoal(const PendulumDynamics& dynamics, const PendulumTask& task, const FuzzyQ& q,
                std::vector<double> x) {
  std::vector<double> next(2);
  for (int k = 1; k <= task.max_steps(); ++k) {
    EXPECT_TRUE(dynamics.Step(x, task.action(q.Greedy(x)), absl::MakeSpan(next)).ok());
    x.swap(next);
    if (task.IsTerminal(x)) return k;
  }
  return -1;
}

class PendulumQIterationTest : public ::testing::Test {
 protected:
  double RandomJ() {
    std::mt19937_64 rng(11);
    std::uniform_int_distribution<int> action(0, task_.num_actions() - 1);
    return EvaluatePolicy(
               dynamics_, task_, [&](absl::Span<const double>) { return action(rng); },
               EvaluationOptions())
        ->j;
  }
  Evaluation Greedy(const FuzzyQ& q) {
    return *EvaluatePolicy(
        dynamics_, task_, [&](absl::Span<const double> x) { return q.Greedy(x); },
        EvaluationOptions());
  }

  const PendulumDynamics dynamics_ = *PendulumDynamics::Create();
  const PendulumTask task_ = *PendulumTask::Create();
};

TEST_F(PendulumQIterationTest, ExactAndLlrModelsSwingUp) {
  const ExactModel exact = *ExactModel::Create(dynamics_, task_);
  QIteration qi = *QIteration::Create(task_, exact, PendulumOptions());
  const QIterationStats stats = qi.Run();
  EXPECT_TRUE(stats.converged);
  EXPECT_EQ(stats.rejected, 0);
  const int steps = StepsToGoal(dynamics_, task_, qi.q(), {M_PI, 0.0});
  EXPECT_GT(steps, 0) << "the exact model's greedy policy did not swing up";
  const Evaluation j_exact = Greedy(qi.q());
  const double j_random = RandomJ();

  LearnedModelOptions llr;
  std::unique_ptr<LearnedModel> learned = *LearnedModel::Create(task_, llr);
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> action(0, task_.num_actions() - 1);
  std::vector<double> s(2), next(2);
  for (int i = 0; i < 20000; ++i) {
    SampleUniformState(task_.state_space(), rng, absl::MakeSpan(s));
    const int a = action(rng);
    ASSERT_TRUE(dynamics_.Step(s, task_.action(a), absl::MakeSpan(next)).ok());
    ASSERT_TRUE(
        learned->Observe(s, a, task_.Reward(s, a, next), next, task_.IsTerminal(next)).ok());
  }
  QIteration qi_llr = *QIteration::Create(task_, *learned, PendulumOptions());
  const QIterationStats stats_llr = qi_llr.Run();
  const int steps_llr = StepsToGoal(dynamics_, task_, qi_llr.q(), {M_PI, 0.0});
  const Evaluation j_llr = Greedy(qi_llr.q());

  std::cout << "grid " << kGridPoints << "x" << kGridPoints << ": exact J = " << j_exact.j << " ("
            << j_exact.reached_terminal << "/100 reach the goal, " << stats.sweeps
            << " sweeps, swing-up from [pi, 0] in " << steps << " steps); LLR J = " << j_llr.j
            << " (" << j_llr.reached_terminal << "/100, " << stats_llr.sweeps << " sweeps, "
            << stats_llr.rejected << " declined, swing-up in " << steps_llr
            << " steps); random J = " << j_random << "\n";
  RecordProperty("j_exact", std::to_string(j_exact.j));
  RecordProperty("j_llr", std::to_string(j_llr.j));
  RecordProperty("j_random", std::to_string(j_random));
  EXPECT_GT(j_exact.j, j_random);
  EXPECT_TRUE(std::isfinite(j_llr.j));
  EXPECT_GT(j_llr.j, j_random);
}

}  // namespace
}  // namespace dynamem
