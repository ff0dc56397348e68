#include "core/sim/pendulum.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/rl/environment.h"
#include "core/sim/two_link_arm.h"
#include "core/util/angle.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

PendulumDynamics MakeDynamics(const PendulumOptions& options = {}) {
  absl::StatusOr<PendulumDynamics> dynamics = PendulumDynamics::Create(options);
  EXPECT_TRUE(dynamics.ok()) << dynamics.status();
  return *dynamics;
}

PendulumTask MakeTask(const PendulumTaskOptions& options = {}) {
  absl::StatusOr<PendulumTask> task = PendulumTask::Create(options);
  EXPECT_TRUE(task.ok()) << task.status();
  return *task;
}

PendulumOptions Conservative() {
  PendulumOptions options;
  options.params.b = 0.0;
  options.back_emf = false;
  return options;
}

std::vector<double> StepOnce(const PendulumDynamics& dynamics, std::vector<double> x, double u) {
  std::vector<double> next(2);
  const double input[1] = {u};
  EXPECT_TRUE(dynamics.Step(x, input, absl::MakeSpan(next)).ok());
  return next;
}

// Largest |E(t) - E(0)| over `steps` samples of free motion from (theta, omega).
double EnergyDrift(const PendulumDynamics& dynamics, double theta, double omega, int steps) {
  std::vector<double> x = {theta, omega};
  const double e0 = dynamics.Energy(theta, omega);
  double drift = 0.0;
  for (int t = 0; t < steps; ++t) {
    x = StepOnce(dynamics, x, 0.0);
    drift = std::max(drift, std::fabs(dynamics.Energy(x[0], x[1]) - e0));
  }
  return drift;
}

TEST(PendulumDynamicsTest, FreeMotionWithoutDampingConservesEnergy) {
  const PendulumDynamics dynamics = MakeDynamics(Conservative());
  const PendulumParams& p = dynamics.options().params;
  const double mgl = p.m * p.g * p.l;
  // 30 s of a large swing (to 0.3 rad from the top) and of a rotation through the top (26 rad/s
  // at the bottom, below the 10 pi clipping limit).
  const double swing = EnergyDrift(dynamics, M_PI - 2.8, 0.0, 1000);
  EXPECT_LT(swing, 1e-5 * mgl);
  EXPECT_LT(EnergyDrift(dynamics, 0.5, 15.0, 1000), 3e-5 * mgl);  // faster: larger error
  // RK4's error is fourth order in the step: twice the substeps, about 16 times less drift.
  PendulumOptions fine = Conservative();
  fine.substeps = 10;
  EXPECT_LT(EnergyDrift(MakeDynamics(fine), M_PI - 2.8, 0.0, 1000), swing / 8.0);
  // The same check sees the damping when it is on: the energy falls by a large fraction.
  const PendulumDynamics damped = MakeDynamics();
  EXPECT_GT(EnergyDrift(damped, M_PI - 2.8, 0.0, 1000), 0.5 * mgl);
}

// Upward zero crossings of phi = theta - pi (the angle from the hanging position), linearly
// interpolated between samples; returns the mean period over the crossings found.
double MeasuredPeriod(const PendulumDynamics& dynamics, double phi0, double duration) {
  std::vector<double> x = {M_PI + phi0, 0.0};
  const double ts = dynamics.sample_time();
  std::vector<double> crossings;
  double previous = phi0;
  for (int k = 1; k * ts <= duration; ++k) {
    x = StepOnce(dynamics, x, 0.0);
    const double phi = WrapAngle(x[0] - M_PI);
    if (previous < 0.0 && phi >= 0.0) {
      crossings.push_back((k - 1) * ts + ts * (-previous) / (phi - previous));
    }
    previous = phi;
  }
  EXPECT_GE(crossings.size(), 5u);
  return (crossings.back() - crossings.front()) / (crossings.size() - 1);
}

TEST(PendulumDynamicsTest, SmallAnglePeriodAboutHangingMatchesClosedForm) {
  PendulumOptions options = Conservative();
  options.sample_time = 1e-3;  // fine samples for the zero crossings
  options.substeps = 1;
  const PendulumDynamics dynamics = MakeDynamics(options);
  const PendulumParams& p = options.params;
  // J phi'' = -m g l phi: T = 2 pi sqrt(J / (m g l)) = 0.5768 s; at 0.01 rad the amplitude
  // lengthens it by phi0^2 / 16 = 6e-6 (relative).
  const double expected = 2.0 * M_PI * std::sqrt(p.J / (p.m * p.g * p.l));
  EXPECT_NEAR(MeasuredPeriod(dynamics, 0.01, 5.0), expected, 2e-5 * expected);
}

TEST(PendulumDynamicsTest, DampedSmallAnglePeriodMatchesClosedForm) {
  PendulumOptions options;
  options.sample_time = 1e-3;
  options.substeps = 1;
  const PendulumDynamics dynamics = MakeDynamics(options);
  const PendulumParams& p = options.params;
  // phi'' = -w0^2 phi - c phi' with c = (b + Kt^2 / KR) / J: damped period 2 pi / sqrt(w0^2 -
  // c^2 / 4), 0.27% longer than the undamped one, well beyond the tolerance.
  const double w0_squared = p.m * p.g * p.l / p.J;
  const double c = (p.b + p.Kt * p.Kt / p.KR) / p.J;
  const double expected = 2.0 * M_PI / std::sqrt(w0_squared - 0.25 * c * c);
  EXPECT_NEAR(MeasuredPeriod(dynamics, 0.01, 3.0), expected, 2e-4 * expected);
}

TEST(PendulumDynamicsTest, ConstantInputSettlesAtTheStaticEquilibrium) {
  const PendulumDynamics dynamics = MakeDynamics();
  const PendulumParams& p = dynamics.options().params;
  // At rest, m g l sin(theta) + (Kt / KR) u = 0: theta = pi + asin((Kt / KR) u / (m g l)).
  std::vector<double> x = {M_PI, 0.0};
  for (int t = 0; t < 1000; ++t) x = StepOnce(dynamics, x, 3.0);  // 30 s, 24 time constants
  const double expected = WrapAngle(M_PI + std::asin(p.Kt / p.KR * 3.0 / (p.m * p.g * p.l)));
  EXPECT_NEAR(x[0], expected, 1e-6);
  EXPECT_NEAR(x[1], 0.0, 1e-6);
}

TEST(PendulumDynamicsTest, FullVoltageCannotLiftTheMassDirectly) {
  // Gravity's 0.0227 Nm beats the motor's 0.0169 Nm: pushing one way from rest never comes near
  // the top; the printed Table 4-1 (1.69 Nm motor, 0.098 Nm gravity) goes straight over it.
  const PendulumTask task = MakeTask();
  for (const PendulumParams& params : {PendulumParams{}, PendulumParams::Table41()}) {
    PendulumOptions options;
    options.params = params;
    const PendulumDynamics dynamics = MakeDynamics(options);
    std::vector<double> x = {M_PI, 0.0};
    double closest = M_PI;
    for (int t = 0; t < 100; ++t) {
      x = StepOnce(dynamics, x, 3.0);
      closest = std::min(closest, std::fabs(x[0]));
    }
    if (params.Kt == PendulumParams{}.Kt) {
      EXPECT_GT(closest, 1.0);
    } else {
      EXPECT_LT(closest, 0.1);
    }
  }
}

TEST(PendulumDynamicsTest, ThetaWrapsToHalfOpenInterval) {
  const PendulumDynamics dynamics = MakeDynamics();
  // Just below pi, turning forwards: the next angle is just above -pi.
  const std::vector<double> next = StepOnce(dynamics, {M_PI - 0.01, 10.0}, 0.0);
  EXPECT_GE(next[0], -M_PI);
  EXPECT_LT(next[0], -M_PI + 0.5);
  // The same physical state written 2 pi lower gives the same next state.
  const std::vector<double> same = StepOnce(dynamics, {M_PI - 0.01 - 2.0 * M_PI, 10.0}, 0.0);
  EXPECT_NEAR(next[0], same[0], 1e-12);
  EXPECT_NEAR(next[1], same[1], 1e-12);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> theta(-10.0, 10.0), omega(-30.0, 30.0), u(-3.0, 3.0);
  for (int i = 0; i < 1000; ++i) {
    const std::vector<double> x = StepOnce(dynamics, {theta(rng), omega(rng)}, u(rng));
    EXPECT_GE(x[0], -M_PI);
    EXPECT_LT(x[0], M_PI);
  }
}

TEST(PendulumDynamicsTest, OmegaIsClippedToTheLimit) {
  PendulumOptions options;
  options.max_velocity = 1.0;
  const PendulumDynamics dynamics = MakeDynamics(options);
  // Falling from near the top speeds up past 1 rad/s within one sample.
  EXPECT_EQ(StepOnce(dynamics, {0.3, 0.9}, 3.0)[1], 1.0);
  EXPECT_EQ(StepOnce(dynamics, {-0.3, -0.9}, -3.0)[1], -1.0);
  // A state at the default limit of 10 pi stays within it.
  const PendulumDynamics fast = MakeDynamics();
  EXPECT_LE(std::fabs(StepOnce(fast, {0.0, 10.0 * M_PI}, 3.0)[1]), 10.0 * M_PI);
  EXPECT_EQ(StepOnce(fast, {0.0, 50.0}, 3.0)[1], 10.0 * M_PI);
}

TEST(PendulumDynamicsTest, StepBackwardInvertsStep) {
  const PendulumDynamics dynamics = MakeDynamics();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> theta(-M_PI, M_PI), omega(-15.0, 15.0);
  for (int i = 0; i < 200; ++i) {
    const std::vector<double> x = {theta(rng), omega(rng)};
    const double u[1] = {i % 3 == 0 ? -3.0 : 3.0};
    std::vector<double> next(2), back(2);
    ASSERT_TRUE(dynamics.Step(x, u, absl::MakeSpan(next)).ok());
    ASSERT_TRUE(dynamics.StepBackward(next, u, absl::MakeSpan(back)).ok());
    EXPECT_NEAR(WrapAngle(back[0] - x[0]), 0.0, 1e-6);
    EXPECT_NEAR(back[1], x[1], 1e-6);
  }
}

TEST(PendulumDynamicsTest, OptionsAreValidated) {
  PendulumOptions options;
  options.substeps = 0;
  EXPECT_NE(PendulumDynamics::Create(options).status().message().find("substeps"),
            std::string::npos);
  options = {};
  options.params.J = 0.0;
  EXPECT_NE(PendulumDynamics::Create(options).status().message().find("params.J"),
            std::string::npos);
  PendulumTaskOptions task;
  task.voltages.clear();
  EXPECT_NE(PendulumTask::Create(task).status().message().find("voltages"), std::string::npos);
  task = {};
  task.max_steps = 0;
  EXPECT_NE(PendulumTask::Create(task).status().message().find("max_steps"), std::string::npos);
}

TEST(PendulumTaskTest, ActionsStartAndStateSpace) {
  const PendulumTask task = MakeTask();
  ASSERT_EQ(task.num_actions(), 3);
  EXPECT_EQ(task.action(0)[0], -3.0);
  EXPECT_EQ(task.action(1)[0], 0.0);
  EXPECT_EQ(task.action(2)[0], 3.0);
  std::mt19937_64 rng(1);
  std::vector<double> start(2);
  task.Start(rng, absl::MakeSpan(start));
  EXPECT_EQ(start, (std::vector<double>{M_PI, 0.0}));
  const StateSpace& space = task.state_space();
  EXPECT_EQ(space.lower, (std::vector<double>{-M_PI, -10.0 * M_PI}));
  EXPECT_EQ(space.upper, (std::vector<double>{M_PI, 10.0 * M_PI}));
  EXPECT_TRUE(space.is_periodic(0));
  EXPECT_FALSE(space.is_periodic(1));
}

TEST(PendulumTaskTest, RewardIsTheLqrCostOfTheChosenState) {
  const std::vector<double> left = {0.5, -2.0};
  const std::vector<double> reached = {-0.25, 4.0};
  // Action 2 = +3 V: -(5 * 0.25^2 + 0.1 * 16 + 0.01 * 9) = -2.0025 of the state reached.
  EXPECT_DOUBLE_EQ(MakeTask().Reward(left, 2, reached), -2.0025);
  PendulumTaskOptions options;
  options.reward_state = PendulumRewardState::kLeft;
  // -(5 * 0.25 + 0.1 * 4 + 0.01 * 9) = -1.74 of the state left.
  EXPECT_DOUBLE_EQ(MakeTask(options).Reward(left, 2, reached), -1.74);
  // The angle enters wrapped: pi + 0.25 costs like -pi + 0.25.
  EXPECT_DOUBLE_EQ(MakeTask().Reward(left, 1, {M_PI + 0.25, 0.0}),
                   -5.0 * std::pow(WrapAngle(M_PI + 0.25), 2));
}

TEST(PendulumTaskTest, GoalRegionIsStrict) {
  const PendulumTask task = MakeTask();
  const double ten_degrees = 10.0 * M_PI / 180.0;
  EXPECT_TRUE(task.IsTerminal(std::vector<double>{0.0, 0.0}));
  EXPECT_TRUE(task.IsTerminal(std::vector<double>{ten_degrees - 1e-9, 0.299}));
  EXPECT_TRUE(task.IsTerminal(std::vector<double>{-ten_degrees + 1e-9, -0.299}));
  EXPECT_TRUE(task.IsTerminal(std::vector<double>{2.0 * M_PI - 0.1, 0.0}));  // wrapped
  EXPECT_FALSE(task.IsTerminal(std::vector<double>{ten_degrees, 0.0}));
  EXPECT_FALSE(task.IsTerminal(std::vector<double>{0.0, 0.3}));
  EXPECT_FALSE(task.IsTerminal(std::vector<double>{0.0, -0.3}));
  EXPECT_FALSE(task.IsTerminal(std::vector<double>{M_PI, 0.0}));
}

TEST(PendulumTaskTest, TrialIsTruncatedAfterTheStepLimit) {
  const PendulumDynamics dynamics = MakeDynamics();
  const PendulumTask task = MakeTask();
  absl::StatusOr<SimulatedEnvironment> env = SimulatedEnvironment::Create(dynamics, task);
  ASSERT_TRUE(env.ok()) << env.status();
  std::mt19937_64 rng(1);
  ASSERT_TRUE(env->Reset(rng).ok());
  // Hanging at rest with 0 V stays there: no goal, 100 steps, then truncation.
  for (int t = 1; t <= 100; ++t) {
    absl::StatusOr<StepOutcome> outcome = env->Step(1);
    ASSERT_TRUE(outcome.ok()) << outcome.status();
    EXPECT_FALSE(outcome->terminal);
    EXPECT_EQ(outcome->truncated, t == 100);
    EXPECT_NEAR(outcome->reward, -5.0 * M_PI * M_PI, 1e-9);
  }
  EXPECT_EQ(env->steps(), 100);
  EXPECT_EQ(env->Step(1).status().code(), absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace dynamem
