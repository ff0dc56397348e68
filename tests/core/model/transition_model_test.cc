#include "core/model/transition_model.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "Eigen/Dense"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;

double Wrap(double x) { return x - 2 * kPi * std::floor(x / (2 * kPi) + 0.5); }

std::unique_ptr<TransitionModel> MakeModel(const TransitionModelOptions& options) {
  absl::StatusOr<std::unique_ptr<TransitionModel>> model = TransitionModel::Create(options);
  EXPECT_TRUE(model.ok()) << model.status();
  return *std::move(model);
}

// s' = A s + B a, r = c^T s + d a, exactly, with discrete actions {-1, 0, 1}.
class LinearSystemTest : public ::testing::Test {
 protected:
  LinearSystemTest() {
    a_ << 1.0, 0.1, -0.2, 0.95;
    b_ << 0.0, 0.1;
    c_ << 0.5, -1.0;
  }
  Eigen::Vector2d Next(const Eigen::Vector2d& s, double a) const { return a_ * s + b_ * a; }
  double Reward(const Eigen::Vector2d& s, double a) const { return c_.dot(s) + 0.2 * a; }

  void Fill(TransitionModel& model, int n, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::uniform_int_distribution<int> action(-1, 1);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d s(u(rng), u(rng));
      const double a = action(rng);
      const Eigen::Vector2d next = Next(s, a);
      ASSERT_TRUE(model.AddTransition({s(0), s(1)}, {a}, Reward(s, a), {next(0), next(1)}).ok());
    }
  }

  Eigen::Matrix2d a_;
  Eigen::Vector2d b_, c_;
};

TEST_F(LinearSystemTest, ForwardPredictionIsExact) {
  TransitionModelOptions options;
  options.state_dim = 2;
  options.action_dim = 1;
  options.forward.k = 6;
  auto model = MakeModel(options);
  Fill(*model, 600, 31);
  std::mt19937_64 rng(32);
  std::uniform_real_distribution<double> u(-0.9, 0.9);
  for (int q = 0; q < 30; ++q) {
    const Eigen::Vector2d s(u(rng), u(rng));
    const double a = q % 3 - 1;
    absl::StatusOr<Prediction> p = model->PredictNext({s(0), s(1)}, {a});
    ASSERT_TRUE(p.ok()) << p.status();
    ASSERT_EQ(p->verdict, Verdict::kAccepted) << p->reason;
    ASSERT_EQ(p->mean.size(), 3u);
    const Eigen::Vector2d next = Next(s, a);
    EXPECT_NEAR(p->mean[0], next(0), 1e-9);
    EXPECT_NEAR(p->mean[1], next(1), 1e-9);
    EXPECT_NEAR(p->mean[2], Reward(s, a), 1e-9);
  }
}

// Algorithm 5 on the exact system: the lead-in of (s', a) is A^{-1} (s' - B a), and the lead-in
// model inherits the forward limits of the state dimensions.
TEST_F(LinearSystemTest, LeadInsInvertTheDynamics) {
  TransitionModelOptions options;
  options.state_dim = 2;
  options.action_dim = 1;
  options.forward.k = 6;
  options.inverse.k = 6;
  options.forward.interval_limit = {1e-6, 1e-6, 1e-6};
  auto model = MakeModel(options);
  EXPECT_EQ(model->inverse_model().options().interval_limit, (std::vector<double>{1e-6, 1e-6}));
  Fill(*model, 900, 33);
  const std::vector<std::vector<double>> actions = {{-1.0}, {0.0}, {1.0}};
  std::mt19937_64 rng(34);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  const Eigen::Matrix2d a_inv = a_.inverse();
  for (int q = 0; q < 20; ++q) {
    const Eigen::Vector2d target(u(rng), u(rng));
    absl::StatusOr<std::vector<LeadIn>> lead_ins = model->LeadIns({target(0), target(1)}, actions);
    ASSERT_TRUE(lead_ins.ok()) << lead_ins.status();
    ASSERT_EQ(lead_ins->size(), 3u);
    for (int i = 0; i < 3; ++i) {
      const LeadIn& lead_in = (*lead_ins)[i];
      EXPECT_EQ(lead_in.action, actions[i]);
      ASSERT_EQ(lead_in.state.verdict, Verdict::kAccepted) << lead_in.state.reason;
      const Eigen::Vector2d s = a_inv * (target - b_ * actions[i][0]);
      EXPECT_NEAR(lead_in.state.mean[0], s(0), 1e-9);
      EXPECT_NEAR(lead_in.state.mean[1], s(1), 1e-9);
    }
  }
}

// With noise, a limit far below the noise level rejects every lead-in: the verdict is reported
// per candidate, not as an error.
TEST_F(LinearSystemTest, LeadInsOverTheLimitAreRejected) {
  TransitionModelOptions options;
  options.state_dim = 2;
  options.action_dim = 1;
  options.inverse.interval_limit = {1e-4, 1e-4};
  auto model = MakeModel(options);
  std::mt19937_64 rng(35);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector2d s(u(rng), u(rng));
    const double a = i % 3 - 1;
    const Eigen::Vector2d next = Next(s, a);
    ASSERT_TRUE(
        model->AddTransition({s(0), s(1)}, {a}, 0.0, {next(0) + noise(rng), next(1) + noise(rng)})
            .ok());
  }
  absl::StatusOr<std::vector<LeadIn>> lead_ins = model->LeadIns({0.1, 0.2}, {{-1.0}, {1.0}});
  ASSERT_TRUE(lead_ins.ok()) << lead_ins.status();
  for (const LeadIn& lead_in : *lead_ins) {
    EXPECT_EQ(lead_in.state.verdict, Verdict::kIntervalTooWide);
    EXPECT_GT(lead_in.state.interval[lead_in.state.failed_output], 1e-4);
  }
}

// A pendulum-like system with a periodic angle: theta' = theta + 0.05 omega (wrapped),
// omega' = omega + 0.1 a. Forward answers and lead-ins cross the seam at theta = +-pi.
TEST(TransitionModelTest, PeriodicStateAcrossTheSeam) {
  TransitionModelOptions options;
  options.state_dim = 2;
  options.action_dim = 1;
  options.state_periods = {2 * kPi, 0.0};
  options.forward.k = 6;
  options.inverse.k = 6;
  auto model = MakeModel(options);
  std::mt19937_64 rng(36);
  std::uniform_real_distribution<double> theta(-kPi, kPi), omega(-2.0, 2.0);
  for (int i = 0; i < 3000; ++i) {
    const double t = theta(rng), w = omega(rng), a = i % 3 - 1;
    ASSERT_TRUE(model->AddTransition({t, w}, {a}, -t * t, {Wrap(t + 0.05 * w), w + 0.1 * a}).ok());
  }
  for (double t : {kPi - 0.02, -kPi + 0.02}) {
    const double w = t > 0 ? 1.0 : -1.0;  // moving across the seam
    absl::StatusOr<Prediction> p = model->PredictNext({t, w}, {1.0});
    ASSERT_TRUE(p.ok()) << p.status();
    ASSERT_NE(p->verdict, Verdict::kNoAnswer) << p->reason;
    EXPECT_NEAR(p->mean[0], Wrap(t + 0.05 * w), 1e-9);
    EXPECT_NEAR(p->mean[1], w + 0.1, 1e-9);

    const double target_theta = Wrap(t + 0.05 * w), target_omega = w;
    absl::StatusOr<std::vector<LeadIn>> lead_ins =
        model->LeadIns({target_theta, target_omega}, {{1.0}});
    ASSERT_TRUE(lead_ins.ok()) << lead_ins.status();
    const Prediction& s = (*lead_ins)[0].state;
    ASSERT_NE(s.verdict, Verdict::kNoAnswer) << s.reason;
    const double lead_omega = target_omega - 0.1;
    EXPECT_NEAR(s.mean[1], lead_omega, 1e-9);
    EXPECT_NEAR(Wrap(s.mean[0] - Wrap(target_theta - 0.05 * lead_omega)), 0.0, 1e-9);
    EXPECT_GE(s.mean[0], -kPi);
    EXPECT_LT(s.mean[0], kPi);
  }
}

TEST(TransitionModelTest, BothMemoriesHoldTheSameIdsUnderEviction) {
  TransitionModelOptions options;
  options.state_dim = 1;
  options.action_dim = 1;
  options.capacity = 50;
  auto model = MakeModel(options);
  std::vector<SampleId> evicted;
  for (int i = 0; i < 80; ++i) {
    absl::StatusOr<SampleId> id =
        model->AddTransition({0.01 * i}, {1.0}, 0.0, {0.02 * i}, &evicted);
    ASSERT_TRUE(id.ok()) << id.status();
    EXPECT_EQ(*id, SampleId(i));
  }
  EXPECT_EQ(model->size(), 50u);
  EXPECT_EQ(model->inverse_memory().size(), 50u);
  ASSERT_EQ(evicted.size(), 30u);
  for (SampleId id = 0; id < 80; ++id) {
    EXPECT_EQ(model->forward_memory().Contains(id), id >= 30);
    EXPECT_EQ(model->inverse_memory().Contains(id), id >= 30);
  }
  // The inverse memory stores (s', a) -> s.
  EXPECT_DOUBLE_EQ(model->inverse_memory().input(40)[0], 0.8);
  EXPECT_DOUBLE_EQ(model->inverse_memory().input(40)[1], 1.0);
  EXPECT_DOUBLE_EQ(model->inverse_memory().output(40)[0], 0.4);
}

// Without lead-ins the model keeps the forward memory only and predicts bit for bit as with
// them, online and deferred, under eviction; asking for lead-ins is FAILED_PRECONDITION.
TEST_F(LinearSystemTest, ForwardOnlyModelPredictsAsTheFullOne) {
  TransitionModelOptions options;
  options.state_dim = 2;
  options.action_dim = 1;
  options.capacity = 1500;
  auto full = MakeModel(options);
  options.lead_ins = false;
  auto forward_only = MakeModel(options);
  auto deferred = MakeModel(options);
  EXPECT_TRUE(full->has_lead_ins());
  EXPECT_FALSE(forward_only->has_lead_ins());
  Fill(*full, 3000, 51);
  Fill(*forward_only, 3000, 51);
  deferred->DeferIndexing();
  Fill(*deferred, 3000, 51);
  deferred->IndexDeferred();
  ASSERT_EQ(forward_only->size(), 1500u);
  ASSERT_EQ(deferred->size(), 1500u);
  std::mt19937_64 rng(52);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const std::vector<double> s = {u(rng), u(rng)};
    const Prediction want = *full->PredictNext(s, {double(i % 3 - 1)});
    for (const TransitionModel* model : {forward_only.get(), deferred.get()}) {
      const Prediction got = *model->PredictNext(s, {double(i % 3 - 1)});
      EXPECT_EQ(got.neighbors, want.neighbors);
      EXPECT_EQ(got.mean, want.mean);
      EXPECT_EQ(got.interval, want.interval);
    }
  }
  const absl::StatusOr<std::vector<LeadIn>> lead_ins =
      forward_only->LeadIns({0.0, 0.0}, {{-1.0}, {0.0}, {1.0}});
  EXPECT_EQ(lead_ins.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(lead_ins.status().message(), HasSubstr("lead_ins = false"));
}

// Deferred indexing covers both memories, and the model built that way predicts bit for bit as
// one filled online (forward and lead-ins, under eviction).
TEST_F(LinearSystemTest, DeferredIndexingAnswersAsOnline) {
  TransitionModelOptions options;
  options.state_dim = 2;
  options.action_dim = 1;
  options.capacity = 1500;
  auto online = MakeModel(options);
  auto bulk = MakeModel(options);
  Fill(*online, 4000, 41);
  bulk->DeferIndexing();
  EXPECT_TRUE(bulk->forward_memory().indexing_deferred());
  EXPECT_TRUE(bulk->inverse_memory().indexing_deferred());
  Fill(*bulk, 4000, 41);
  bulk->IndexDeferred();
  EXPECT_FALSE(bulk->forward_memory().indexing_deferred());
  EXPECT_FALSE(bulk->inverse_memory().indexing_deferred());
  // At capacity, IndexDeferred puts the samples in the dynamic tree, which takes the evictions
  // in place (Memory::IndexDeferred).
  EXPECT_EQ(bulk->inverse_memory().index_stats().dynamic_size, 1500u);
  EXPECT_EQ(bulk->inverse_memory().index_stats().main_size, 0u);
  ASSERT_EQ(bulk->size(), online->size());
  std::mt19937_64 rng(43);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const std::vector<std::vector<double>> actions = {{-1.0}, {0.0}, {1.0}};
  for (int i = 0; i < 200; ++i) {
    const std::vector<double> s = {u(rng), u(rng)};
    const Prediction want = *online->PredictNext(s, {double(i % 3 - 1)});
    const Prediction got = *bulk->PredictNext(s, {double(i % 3 - 1)});
    EXPECT_EQ(got.neighbors, want.neighbors);
    EXPECT_EQ(got.mean, want.mean);
    EXPECT_EQ(got.interval, want.interval);
    const std::vector<LeadIn> want_in = *online->LeadIns(s, actions);
    const std::vector<LeadIn> got_in = *bulk->LeadIns(s, actions);
    for (size_t a = 0; a < actions.size(); ++a) {
      EXPECT_EQ(got_in[a].state.neighbors, want_in[a].state.neighbors);
      EXPECT_EQ(got_in[a].state.mean, want_in[a].state.mean);
      EXPECT_EQ(got_in[a].state.interval, want_in[a].state.interval);
    }
  }
}

// A prediction is either no answer (with a reason) or finite, also when the stored values are
// so large that the fit's sums overflow.
void ExpectNoAnswerOrFinite(const Prediction& p) {
  if (p.verdict == Verdict::kNoAnswer) {
    EXPECT_FALSE(p.reason.empty());
    EXPECT_TRUE(p.mean.empty());
    return;
  }
  for (double v : p.mean) EXPECT_TRUE(std::isfinite(v)) << v;
  for (double v : p.interval) EXPECT_TRUE(std::isfinite(v)) << v;
}

TEST(TransitionModelTest, OverflowingFitsAreNeverAnsweredWithNonFiniteValues) {
  TransitionModelOptions options;
  options.state_dim = 1;
  options.action_dim = 1;
  options.forward.k = 5;
  options.inverse.k = 5;
  // Forward: next states and rewards near the largest double.
  auto forward = MakeModel(options);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(forward->AddTransition({1.0 * i}, {0.0}, 1e308, {1e308}).ok());
  }
  absl::StatusOr<Prediction> next = forward->PredictNext({2.0}, {0.0});
  ASSERT_TRUE(next.ok()) << next.status();
  EXPECT_EQ(next->verdict, Verdict::kNoAnswer);
  ExpectNoAnswerOrFinite(*next);
  // Inverse: lead-in states near the largest double.
  auto inverse = MakeModel(options);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(inverse->AddTransition({1e308}, {0.0}, 0.0, {1.0 * i}).ok());
  }
  absl::StatusOr<std::vector<LeadIn>> lead_ins = inverse->LeadIns({2.0}, {{0.0}});
  ASSERT_TRUE(lead_ins.ok()) << lead_ins.status();
  ASSERT_EQ(lead_ins->size(), 1u);
  EXPECT_EQ((*lead_ins)[0].state.verdict, Verdict::kNoAnswer);
  ExpectNoAnswerOrFinite((*lead_ins)[0].state);
}

TEST(TransitionModelTest, InvalidInputsNameTheField) {
  TransitionModelOptions options;
  options.state_dim = 2;
  options.action_dim = 1;
  auto model = MakeModel(options);
  EXPECT_THAT(model->AddTransition({1.0}, {0.0}, 0.0, {1.0, 2.0}).status().message(),
              HasSubstr("state: has 1 values, expected 2"));
  EXPECT_THAT(model->AddTransition({1.0, 2.0}, {0.0}, 0.0, {1.0, NAN}).status().message(),
              HasSubstr("next_state[1]: must be finite"));
  EXPECT_THAT(model->AddTransition({1.0, 2.0}, {0.0}, INFINITY, {1.0, 2.0}).status().message(),
              HasSubstr("reward: must be finite"));
  EXPECT_EQ(model->size(), 0u);
  EXPECT_THAT(model->PredictNext({1.0, 2.0}, {}).status().message(),
              HasSubstr("action: has 0 values, expected 1"));
  EXPECT_THAT(model->LeadIns({1.0, 2.0}, {{0.0}, {0.0, 1.0}}).status().message(),
              HasSubstr("actions[1]: has 2 values"));

  auto invalid = [](auto mutate, const std::string& message) {
    TransitionModelOptions o;
    o.state_dim = 2;
    o.action_dim = 1;
    mutate(o);
    const absl::Status status = TransitionModel::Create(o).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << message;
    EXPECT_THAT(status.message(), HasSubstr(message));
  };
  invalid([](TransitionModelOptions& o) { o.state_dim = 0; }, "state_dim: must be in [1, 4096]");
  invalid([](TransitionModelOptions& o) { o.action_scales = {0.0}; }, "action_scales[0]");
  invalid([](TransitionModelOptions& o) { o.state_periods = {1.0}; }, "state_periods: has 1");
  invalid(
      [](TransitionModelOptions& o) {
        o.forward.interval_limit = {1.0, 1.0};
      },
      "forward.interval_limit: has 2 values, expected 0 (no limit) or output_dim = 3");
  invalid([](TransitionModelOptions& o) { o.inverse.k = 1; }, "inverse.k: must be in [3, 4096]");
  invalid(
      [](TransitionModelOptions& o) {
        o.forward.periodic_outputs = {{0, 1.0, 0}};
      },
      "forward.periodic_outputs: must be empty");
}

}  // namespace
}  // namespace dynamem
