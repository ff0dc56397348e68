#include "core/model/llr_model.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

// GCC 12 reports -Wmaybe-uninitialized inside Eigen's AVX-512 GEMM kernels (a false positive of
// the intrinsics headers); the reference computations below use dynamic-size products.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "Eigen/Dense"
#include "core/model/student_t.h"
#include "core/sim/test_functions.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;

std::unique_ptr<Memory> MakeMemory(int dx, int dy, const MetricOptions& metric = {}) {
  MemoryOptions options;
  options.input_dim = dx;
  options.output_dim = dy;
  options.metric = metric;
  absl::StatusOr<std::unique_ptr<Memory>> memory = Memory::Create(options);
  EXPECT_TRUE(memory.ok()) << memory.status();
  return *std::move(memory);
}

LlrModel MakeModel(const Memory& memory, const LlrOptions& options) {
  absl::StatusOr<LlrModel> model = LlrModel::Create(memory, options);
  EXPECT_TRUE(model.ok()) << model.status();
  return *std::move(model);
}

Prediction MustPredict(const LlrModel& model, std::vector<double> query) {
  absl::StatusOr<Prediction> p = model.Predict(query);
  EXPECT_TRUE(p.ok()) << p.status();
  return *std::move(p);
}

SampleId MustAdd(Memory& memory, const std::vector<double>& x, const std::vector<double>& y) {
  absl::StatusOr<SampleId> id = memory.Add(x, y);
  EXPECT_TRUE(id.ok()) << id.status();
  return *id;
}

double Wrap(double x) { return x - 2 * kPi * std::floor(x / (2 * kPi) + 0.5); }

// The thesis' 1-D data set of Section 3-4-1: N uniform samples of Eq. (3-3) on [0, 1] with noise
// of variance 0.01.
std::unique_ptr<Memory> ThesisDataSet(int n, uint64_t seed, std::vector<SampleId>* ids = nullptr) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.1);
  auto memory = MakeMemory(1, 1);
  for (int i = 0; i < n; ++i) {
    const double x = u(rng);
    const SampleId id = MustAdd(*memory, {x}, {ThesisTestFunction(x) + noise(rng)});
    if (ids != nullptr) ids->push_back(id);
  }
  return memory;
}

TEST(LlrModelTest, RecoversExactLinearFunction) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (auto [dx, dy, k] : {std::tuple{3, 3, 5}, {6, 4, 10}, {2, 5, 7}}) {
    Eigen::MatrixXd b = Eigen::MatrixXd::NullaryExpr(dx, dy, [&] { return u(rng); });
    Eigen::VectorXd c = Eigen::VectorXd::NullaryExpr(dy, [&] { return u(rng); });
    auto f = [&](const std::vector<double>& x) {
      Eigen::VectorXd y = c + b.transpose() * Eigen::Map<const Eigen::VectorXd>(x.data(), dx);
      return std::vector<double>(y.data(), y.data() + dy);
    };
    auto memory = MakeMemory(dx, dy);
    for (int i = 0; i < 300; ++i) {
      std::vector<double> x(dx);
      for (double& v : x) v = u(rng);
      MustAdd(*memory, x, f(x));
    }
    LlrOptions options;
    options.k = k;
    const LlrModel model = MakeModel(*memory, options);
    for (int q = 0; q < 20; ++q) {
      std::vector<double> x(dx);
      for (double& v : x) v = u(rng);
      const Prediction p = MustPredict(model, x);
      ASSERT_EQ(p.verdict, Verdict::kAccepted) << p.reason;
      EXPECT_EQ(p.k, k);
      EXPECT_EQ(p.dof, k - dx - 1);
      EXPECT_EQ(p.neighbors.size(), size_t(k));
      const std::vector<double> truth = f(x);
      for (int j = 0; j < dy; ++j) {
        EXPECT_NEAR(p.mean[j], truth[j], 1e-10);
        EXPECT_LT(p.interval[j], 1e-8);
      }
    }
  }
}

// On linear data with Gaussian noise the 100(1-alpha)% interval must cover a fresh observation
// at the query in 100(1-alpha)% of the draws (standard error ~0.15% over 20000 draws).
TEST(LlrModelTest, PredictionIntervalsHaveNominalCoverage) {
  constexpr int kDraws = 20000;
  constexpr int kK = 8;
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  for (double confidence : {0.95, 0.90}) {
    auto memory = MakeMemory(2, 2);
    LlrOptions options;
    options.k = kK;
    options.confidence = confidence;
    const LlrModel model = MakeModel(*memory, options);
    auto f = [](double x0, double x1, int j) {
      return j == 0 ? 1.0 + 2.0 * x0 - x1 : -0.5 * x0 + 3.0 * x1;
    };
    int covered[2] = {0, 0};
    std::vector<SampleId> ids;
    for (int draw = 0; draw < kDraws; ++draw) {
      for (SampleId id : ids) ASSERT_TRUE(memory->Remove(id).ok());
      ids.clear();
      for (int i = 0; i < kK; ++i) {
        const double x0 = u(rng), x1 = u(rng);
        ids.push_back(
            MustAdd(*memory, {x0, x1}, {f(x0, x1, 0) + noise(rng), f(x0, x1, 1) + noise(rng)}));
      }
      const double q0 = 1.2 * u(rng), q1 = 1.2 * u(rng);
      const Prediction p = MustPredict(model, {q0, q1});
      ASSERT_EQ(p.verdict, Verdict::kAccepted) << p.reason;
      for (int j = 0; j < 2; ++j) {
        const double observed = f(q0, q1, j) + noise(rng);
        if (std::fabs(observed - p.mean[j]) <= p.interval[j]) ++covered[j];
      }
    }
    for (int j = 0; j < 2; ++j) {
      EXPECT_NEAR(double(covered[j]) / kDraws, confidence, 0.01)
          << "confidence " << confidence << " output " << j;
    }
  }
}

// A discrete action shared by all neighbours is dropped: the answer is exact on linear data and
// the interval is t_{alpha/2, K-p} s sqrt(1 + h_q) with p = 3 (two state inputs and the bias).
TEST(LlrModelTest, ConstantActionColumnIsDroppedAndDofAdjusted) {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.1);
  constexpr int kK = 7;
  auto exact = MakeMemory(3, 1);
  auto noisy = MakeMemory(3, 1);
  Eigen::MatrixXd x(kK, 3);
  Eigen::VectorXd y(kK);
  for (int i = 0; i < kK; ++i) {
    const double s0 = u(rng), s1 = u(rng), a = 1.0;
    MustAdd(*exact, {s0, s1, a}, {0.5 + s0 - 2.0 * s1 + 0.3 * a});
    y(i) = 0.5 + s0 - 2.0 * s1 + 0.3 * a + noise(rng);
    MustAdd(*noisy, {s0, s1, a}, {y(i)});
    x.row(i) << s0, s1, 1.0;
  }
  LlrOptions options;
  options.k = kK;
  const std::vector<double> query = {0.2, -0.3, 1.0};
  const Prediction pe = MustPredict(MakeModel(*exact, options), query);
  ASSERT_EQ(pe.verdict, Verdict::kAccepted) << pe.reason;
  EXPECT_NEAR(pe.mean[0], 0.5 + 0.2 + 0.6 + 0.3, 1e-10);
  EXPECT_EQ(pe.dof, kK - 3);

  const Prediction pn = MustPredict(MakeModel(*noisy, options), query);
  ASSERT_EQ(pn.verdict, Verdict::kAccepted) << pn.reason;
  EXPECT_EQ(pn.dof, kK - 3);
  const Eigen::Matrix3d inv = (x.transpose() * x).inverse();
  const Eigen::Vector3d beta = inv * x.transpose() * y;
  const Eigen::Vector3d xq(0.2, -0.3, 1.0);
  const double s2 = (y - x * beta).squaredNorm() / (kK - 3);
  const double interval = StudentTQuantile(0.05, kK - 3) * std::sqrt(s2 * (1.0 + xq.dot(inv * xq)));
  EXPECT_NEAR(pn.mean[0], xq.dot(beta), 1e-12);
  EXPECT_NEAR(pn.interval[0], interval, 1e-12);
}

TEST(LlrModelTest, DegenerateNeighbourhoodsGiveNoAnswerWithReason) {
  LlrOptions options;
  options.k = 6;
  auto expect_no_answer = [&](const Memory& memory, const std::string& reason) {
    const Prediction p = MustPredict(MakeModel(memory, options), {0.1, 0.2, 0.3});
    EXPECT_EQ(p.verdict, Verdict::kNoAnswer);
    EXPECT_THAT(p.reason, HasSubstr(reason));
    EXPECT_TRUE(p.mean.empty());
    EXPECT_TRUE(p.interval.empty());
  };
  auto empty = MakeMemory(3, 1);
  expect_no_answer(*empty, "the memory is empty");

  auto small = MakeMemory(3, 1);
  for (int i = 0; i < 4; ++i) MustAdd(*small, {i * 0.1, i * 0.3, i * i * 0.1}, {1.0 * i});
  expect_no_answer(*small, "only 4 samples in reach; k = 6 needed");

  auto duplicates = MakeMemory(3, 1);
  const std::vector<std::vector<double>> points = {{0, 0, 0}, {1, 0, 0.5}, {0, 1, 1}};
  for (int i = 0; i < 6; ++i) MustAdd(*duplicates, points[i % 3], {1.0 * i});
  expect_no_answer(*duplicates, "duplicate points: only 3 distinct inputs among K = 6");

  auto identical = MakeMemory(3, 1);
  for (int i = 0; i < 6; ++i) MustAdd(*identical, {0.5, 0.5, 0.5}, {1.0 * i});
  expect_no_answer(*identical, "all 6 neighbour inputs are identical");

  auto collinear = MakeMemory(3, 1);
  for (int i = 0; i < 6; ++i) {
    MustAdd(*collinear, {0.1 * i, 0.2 * i * i, 0.3 * i}, {1.0 * i});
  }
  expect_no_answer(*collinear, "collinear neighbour inputs");

  // K = 4 neighbours cannot fit 3 slopes, the bias and a noise estimate.
  options.k = 4;
  auto few = MakeMemory(3, 1);
  for (int i = 0; i < 10; ++i) MustAdd(*few, {0.1 * i, std::sin(i), std::cos(3.0 * i)}, {1.0});
  expect_no_answer(*few, "too few neighbours: K = 4 for p = 4");
}

// Outputs near the largest double overflow the fit's sums: the answer is then "no answer" with
// a reason, never a NaN or infinite mean or interval taken as accepted.
TEST(LlrModelTest, OverflowingFitsGiveNoAnswerNeverNonFinite) {
  auto memory = MakeMemory(1, 1);
  for (int i = 0; i < 5; ++i) MustAdd(*memory, {1.0 * i}, {1e308});
  for (Estimator estimator : {Estimator::kLinear, Estimator::kMean}) {
    for (bool limited : {false, true}) {
      SCOPED_TRACE(static_cast<int>(estimator) * 2 + limited);
      LlrOptions options;
      options.estimator = estimator;
      options.k = 5;
      if (limited) options.interval_limit = {std::numeric_limits<double>::infinity()};
      const Prediction p = MustPredict(MakeModel(*memory, options), {2.0});
      if (p.verdict == Verdict::kNoAnswer) {
        EXPECT_THAT(p.reason, HasSubstr("not finite"));
        EXPECT_TRUE(p.mean.empty());
        EXPECT_TRUE(p.interval.empty());
      } else {
        ASSERT_EQ(p.mean.size(), 1u);
        EXPECT_TRUE(std::isfinite(p.mean[0])) << p.mean[0];
        if (estimator == Estimator::kLinear) {
          EXPECT_TRUE(std::isfinite(p.interval[0])) << p.interval[0];
        }
      }
    }
  }
  // Leave-one-out over that memory answers no point: refused, not an RMS of NaN.
  absl::StatusOr<GlobalKResult> global = SelectGlobalK(*memory, LlrOptions{}, 3, 4);
  if (global.ok()) {
    for (double rms : global->rms) EXPECT_TRUE(std::isfinite(rms)) << rms;
  } else {
    EXPECT_EQ(global.status().code(), absl::StatusCode::kFailedPrecondition);
  }
}

// A finite prediction whose squared error against a validation output overflows: that point is
// skipped (as one without an answer), so every RMS stays finite and comparable.
TEST(LlrModelTest, GlobalKSkipsPointsWhoseErrorOverflows) {
  auto memory = MakeMemory(1, 1);
  for (int i = 0; i < 10; ++i) MustAdd(*memory, {1.0 * i}, {1e150 + i});
  const std::vector<LabeledSample> validation = {{{4.5}, {1e150}}, {{5.5}, {-1e308}}};
  absl::StatusOr<GlobalKResult> result = SelectGlobalK(*memory, LlrOptions{}, 3, 5, validation);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->evaluated, 1);
  EXPECT_EQ(result->skipped, 1);
  for (double rms : result->rms) EXPECT_TRUE(std::isfinite(rms)) << rms;
}

// theta' = theta + 0.05 omega + 0.02 wrapped into [-pi, pi): near pi, neighbours and answers lie
// on both sides of the seam.
TEST(LlrModelTest, PeriodicOutputAcrossTheSeam) {
  MetricOptions metric;
  metric.periods = {2 * kPi, 0.0};
  auto memory = MakeMemory(2, 2, metric);
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> theta(-kPi, kPi), omega(-2.0, 2.0);
  for (int i = 0; i < 2000; ++i) {
    const double t = theta(rng), w = omega(rng);
    MustAdd(*memory, {t, w}, {Wrap(t + 0.05 * w + 0.02), 0.9 * w});
  }
  for (int reference : {0, -1}) {
    LlrOptions options;
    options.k = 8;
    options.periodic_outputs = {{0, 2 * kPi, reference}};
    const LlrModel model = MakeModel(*memory, options);
    for (double t : {kPi - 0.01, kPi - 0.05, -kPi + 0.01}) {
      for (double w : {-1.5, 1.0, 1.9}) {
        const Prediction p = MustPredict(model, {t, w});
        ASSERT_NE(p.verdict, Verdict::kNoAnswer) << p.reason;
        const double truth = Wrap(t + 0.05 * w + 0.02);
        EXPECT_NEAR(p.mean[0], truth, 1e-9) << "theta " << t << " omega " << w;
        EXPECT_GE(p.mean[0], -kPi);
        EXPECT_LT(p.mean[0], kPi);
        EXPECT_LT(p.interval[0], 1e-8);
        EXPECT_NEAR(p.mean[1], 0.9 * w, 1e-9);
      }
    }
  }
  // Without the periodic output the same query averages values near +pi and -pi: far off.
  LlrOptions plain;
  plain.k = 8;
  const Prediction p = MustPredict(MakeModel(*memory, plain), {kPi - 0.01, 1.0});
  EXPECT_GT(std::fabs(Wrap(p.mean[0] - Wrap(kPi + 0.06))), 0.1);
}

TEST(LlrModelTest, AcceptanceNamesTheFirstFailedOutput) {
  std::mt19937_64 rng(15);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.2);
  auto memory = MakeMemory(2, 3);
  for (int i = 0; i < 500; ++i) {
    const double a = u(rng), b = u(rng);
    // Output 0 exact, output 1 noisy, output 2 very noisy.
    MustAdd(*memory, {a, b}, {a + b, a - b + noise(rng), 2.0 * a + 10.0 * noise(rng)});
  }
  LlrOptions options;
  options.k = 10;
  const std::vector<double> query = {0.1, -0.2};
  const Prediction free = MustPredict(MakeModel(*memory, options), query);
  ASSERT_EQ(free.verdict, Verdict::kAccepted);
  EXPECT_LT(free.interval[0], 1e-8);
  ASSERT_LT(free.interval[1], free.interval[2]);

  auto judge = [&](std::vector<double> limit) {
    options.interval_limit = limit;
    return MustPredict(MakeModel(*memory, options), query);
  };
  const Prediction none_fail = judge({1e-6, free.interval[1], free.interval[2]});
  EXPECT_EQ(none_fail.verdict, Verdict::kAccepted);
  EXPECT_EQ(none_fail.failed_output, -1);
  const Prediction second = judge({1e-6, 0.999 * free.interval[1], 1e9});
  EXPECT_EQ(second.verdict, Verdict::kIntervalTooWide);
  EXPECT_EQ(second.failed_output, 1);
  EXPECT_EQ(second.mean, free.mean);  // the answer is still reported
  const Prediction first = judge({0.0, 0.0, 0.0});
  EXPECT_EQ(first.verdict, Verdict::kIntervalTooWide);
  const Prediction third = judge({1.0, 1e9, 0.999 * free.interval[2]});
  EXPECT_EQ(third.failed_output, 2);
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(judge({inf, inf, inf}).verdict, Verdict::kAccepted);
}

// Local K equals a brute loop over fixed-K models with the documented score.
TEST(LlrModelTest, LocalKPicksTheSmallestIntervalScore) {
  std::mt19937_64 rng(16);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.1);
  auto memory = MakeMemory(1, 2);
  for (int i = 0; i < 100; ++i) {
    const double x = u(rng);
    MustAdd(*memory, {x}, {ThesisTestFunction(x) + noise(rng), 3.0 * x * x + 0.3 * noise(rng)});
  }
  for (const std::vector<double>& limit : {std::vector<double>{}, {0.1, 1.0}}) {
    LlrOptions local;
    local.k_selection = KSelection::kLocal;
    local.k_min = 3;
    local.k_max = 15;
    local.interval_limit = limit;
    const LlrModel model = MakeModel(*memory, local);
    int distinct_ks = 0, last_k = -1;
    for (int q = 0; q <= 40; ++q) {
      const double x = q / 40.0;
      const Prediction p = MustPredict(model, {x});
      ASSERT_NE(p.verdict, Verdict::kNoAnswer) << p.reason;
      int best_k = -1;
      double best = 0.0;
      Prediction best_p;
      for (int k = local.k_min; k <= local.k_max; ++k) {
        LlrOptions fixed = local;
        fixed.k_selection = KSelection::kFixed;
        fixed.k = k;
        const Prediction pk = MustPredict(MakeModel(*memory, fixed), {x});
        if (pk.verdict == Verdict::kNoAnswer) continue;
        double score = 0.0;
        for (int j = 0; j < 2; ++j) {
          score = std::max(score, limit.empty() ? pk.interval[j] : pk.interval[j] / limit[j]);
        }
        if (best_k < 0 || score < best) {
          best_k = k;
          best = score;
          best_p = pk;
        }
      }
      EXPECT_EQ(p.k, best_k) << "x " << x;
      EXPECT_EQ(p.mean, best_p.mean);
      EXPECT_EQ(p.interval, best_p.interval);
      EXPECT_EQ(p.neighbors, best_p.neighbors);
      if (p.k != last_k) ++distinct_ks;
      last_k = p.k;
    }
    EXPECT_GT(distinct_ks, 3);  // K really varies over the domain
  }
}

// Brute leave-one-out: a memory without the point, a fixed-K model, the squared error.
TEST(LlrModelTest, GlobalKMatchesBruteLeaveOneOut) {
  std::vector<SampleId> ids;
  auto memory = ThesisDataSet(60, 17, &ids);
  LlrOptions base;
  const int k_min = 3, k_max = 10;
  absl::StatusOr<GlobalKResult> result = SelectGlobalK(*memory, base, k_min, k_max);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->ks.size(), size_t(k_max - k_min + 1));
  std::vector<double> sum(k_max - k_min + 1, 0.0);
  for (SampleId left_out : ids) {
    auto rest = MakeMemory(1, 1);
    for (SampleId id : ids) {
      if (id == left_out) continue;
      MustAdd(*rest, {memory->input(id)[0]}, {memory->output(id)[0]});
    }
    for (int k = k_min; k <= k_max; ++k) {
      LlrOptions options = base;
      options.k = k;
      const Prediction p = MustPredict(MakeModel(*rest, options), {memory->input(left_out)[0]});
      ASSERT_NE(p.verdict, Verdict::kNoAnswer) << p.reason;
      const double e = p.mean[0] - memory->output(left_out)[0];
      sum[k - k_min] += e * e;
    }
  }
  EXPECT_EQ(result->evaluated, 60);
  EXPECT_EQ(result->skipped, 0);
  int best_k = k_min;
  for (int k = k_min; k <= k_max; ++k) {
    const double rms = std::sqrt(sum[k - k_min] / 60);
    EXPECT_EQ(result->ks[k - k_min], k);
    EXPECT_NEAR(result->rms[k - k_min], rms, 1e-12) << k;
    if (rms < std::sqrt(sum[best_k - k_min] / 60)) best_k = k;
  }
  EXPECT_EQ(result->best_k, best_k);
}

TEST(LlrModelTest, GlobalKOverAValidationSet) {
  auto memory = ThesisDataSet(100, 18);
  std::mt19937_64 rng(19);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<LabeledSample> validation;
  for (int i = 0; i < 50; ++i) {
    const double x = u(rng);
    validation.push_back({{x}, {ThesisTestFunction(x)}});
  }
  LlrOptions base;
  absl::StatusOr<GlobalKResult> result = SelectGlobalK(*memory, base, 3, 12, validation);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->evaluated, 50);
  for (int k = 3; k <= 12; ++k) {
    LlrOptions options = base;
    options.k = k;
    const LlrModel model = MakeModel(*memory, options);
    double sum = 0.0;
    for (const LabeledSample& s : validation) {
      const double e = MustPredict(model, s.input).mean[0] - s.output[0];
      sum += e * e;
    }
    EXPECT_NEAR(result->rms[k - 3], std::sqrt(sum / 50), 1e-12) << k;
  }
  EXPECT_EQ(
      result->best_k,
      result->ks[std::min_element(result->rms.begin(), result->rms.end()) - result->rms.begin()]);

  EXPECT_EQ(SelectGlobalK(*memory, base, 5, 4).status().code(), absl::StatusCode::kInvalidArgument);
  validation[3].input = {std::nan("")};
  EXPECT_THAT(SelectGlobalK(*memory, base, 3, 5, validation).status().message(),
              HasSubstr("validation[3].input[0]"));
}

TEST(LlrModelTest, BaselinesMatchHandComputations) {
  auto memory = MakeMemory(1, 2);
  // x: 0.0, 1.0, 2.0, 4.0, 8.0 with outputs (x^2, -x).
  for (double x : {0.0, 1.0, 2.0, 4.0, 8.0}) MustAdd(*memory, {x}, {x * x, -x});
  const double inf = std::numeric_limits<double>::infinity();

  LlrOptions nearest;
  nearest.estimator = Estimator::kNearest;
  const Prediction pn = MustPredict(MakeModel(*memory, nearest), {2.9});
  EXPECT_EQ(pn.verdict, Verdict::kAccepted);
  EXPECT_EQ(pn.mean, (std::vector<double>{4.0, -2.0}));
  EXPECT_EQ(pn.interval, (std::vector<double>{inf, inf}));
  EXPECT_EQ(pn.k, 1);
  EXPECT_EQ(pn.neighbors, (std::vector<SampleId>{2}));

  LlrOptions mean;
  mean.estimator = Estimator::kMean;
  mean.k = 3;
  const Prediction pm = MustPredict(MakeModel(*memory, mean), {2.9});
  // The 3 nearest of 2.9 are 2, 4 and 1.
  EXPECT_EQ(pm.neighbors, (std::vector<SampleId>{2, 3, 1}));
  EXPECT_NEAR(pm.mean[0], (4.0 + 16.0 + 1.0) / 3, 1e-15);
  EXPECT_NEAR(pm.mean[1], -(2.0 + 4.0 + 1.0) / 3, 1e-15);
  EXPECT_EQ(pm.interval[0], inf);

  // Infinite intervals fail any limit.
  mean.interval_limit = {1e9, 1e9};
  const Prediction limited = MustPredict(MakeModel(*memory, mean), {2.9});
  EXPECT_EQ(limited.verdict, Verdict::kIntervalTooWide);
  EXPECT_EQ(limited.failed_output, 0);

  // A periodic mean across the seam: 3.1 and -3.1 average to pi, not to 0.
  auto angles = MakeMemory(1, 1);
  MustAdd(*angles, {0.0}, {3.1});
  MustAdd(*angles, {0.1}, {-3.1});
  LlrOptions periodic;
  periodic.estimator = Estimator::kMean;
  periodic.k = 2;
  periodic.periodic_outputs = {{0, 2 * kPi, -1}};
  const Prediction pp = MustPredict(MakeModel(*angles, periodic), {0.0});
  EXPECT_NEAR(std::fabs(pp.mean[0]), kPi, 1e-12);
}

// The data set of thesis Fig. 3-7: the 1-D data set with four samples replaced by faulty data at
// x = 0.2, 0.4, 0.6, 0.8, `spike` above the function (in units of y; the noise sd is 0.1).
struct OutlierDataSet {
  std::unique_ptr<Memory> memory = MakeMemory(1, 1);
  std::vector<SampleId> outlier_ids;
  std::vector<double> outlier_x = {0.2, 0.4, 0.6, 0.8};
};

OutlierDataSet MakeOutlierDataSet(uint64_t seed, double spike) {
  OutlierDataSet data;
  std::vector<SampleId> ids;
  auto clean = ThesisDataSet(100, seed, &ids);
  for (size_t i = 0; i < ids.size(); ++i) {
    if (i < data.outlier_x.size()) {
      const double x = data.outlier_x[i];
      data.outlier_ids.push_back(MustAdd(*data.memory, {x}, {ThesisTestFunction(x) + spike}));
    } else {
      MustAdd(*data.memory, {clean->input(ids[i])[0]}, {clean->output(ids[i])[0]});
    }
  }
  return data;
}

struct PressOutcome {
  int queries = 0;                                // queries whose neighbourhood holds an outlier
  int flagged = 0;                                // ... and PRESS left that outlier out
  double error2_press = 0.0, error2_plain = 0.0;  // over the flagged queries
  int narrower = 0;                               // flagged queries with a narrower interval
};

// Queries within 0.02 of each outlier, PRESS against the plain fit.
PressOutcome RunPress(const OutlierDataSet& data, int k, OutlierRule rule,
                      std::vector<int>* flagged_per_outlier) {
  LlrOptions options;
  options.k = k;
  options.outlier_rule = rule;
  options.reject_outliers = true;
  const LlrModel press = MakeModel(*data.memory, options);
  options.reject_outliers = false;
  const LlrModel plain = MakeModel(*data.memory, options);
  PressOutcome outcome;
  flagged_per_outlier->assign(data.outlier_x.size(), 0);
  for (size_t o = 0; o < data.outlier_x.size(); ++o) {
    for (int step = -4; step <= 4; ++step) {
      const double x = data.outlier_x[o] + 0.005 * step;
      const Prediction p = MustPredict(press, {x});
      const SampleId id = data.outlier_ids[o];
      if (std::find(p.neighbors.begin(), p.neighbors.end(), id) == p.neighbors.end()) continue;
      ++outcome.queries;
      EXPECT_NE(p.verdict, Verdict::kNoAnswer) << p.reason;
      EXPECT_EQ(p.k + p.outliers.size(), size_t(k));
      EXPECT_LE(p.dof, p.k - 2);
      if (std::find(p.outliers.begin(), p.outliers.end(), id) == p.outliers.end()) continue;
      ++outcome.flagged;
      ++(*flagged_per_outlier)[o];
      const Prediction q = MustPredict(plain, {x});
      outcome.error2_press += std::pow(p.mean[0] - ThesisTestFunction(x), 2);
      outcome.error2_plain += std::pow(q.mean[0] - ThesisTestFunction(x), 2);
      if (p.interval[0] < q.interval[0]) ++outcome.narrower;
    }
  }
  return outcome;
}

struct PressTotals {
  PressOutcome outcome;
  int outliers_found = 0;  // outliers flagged by at least one neighbourhood, over all data sets
};

PressTotals RunPressOverSeeds(int k, OutlierRule rule, double spike) {
  PressTotals total;
  for (uint64_t seed = 20; seed < 40; ++seed) {
    std::vector<int> per_outlier;
    const PressOutcome outcome = RunPress(MakeOutlierDataSet(seed, spike), k, rule, &per_outlier);
    total.outcome.queries += outcome.queries;
    total.outcome.flagged += outcome.flagged;
    total.outcome.error2_press += outcome.error2_press;
    total.outcome.error2_plain += outcome.error2_plain;
    for (int flagged : per_outlier) total.outliers_found += flagged > 0;
  }
  return total;
}

// With the thesis' K = 4 a 1-D fit keeps K - p = 2 degrees of freedom and the deleted noise
// estimate s_(i) only one, so the default rule (the 5% tail of t(1), |t| > 12.7) finds only gross
// errors, and in a single data set not reliably: hence 20 data sets, with faulty values 15 noise
// standard deviations off. Measured: 55% of the neighbourhoods holding an outlier flag it, 69 of
// the 80 outliers are flagged somewhere, and the flagged answers' squared error drops.
TEST(LlrModelTest, PressFindsTheThesisOutliersWithKFour) {
  const PressTotals total = RunPressOverSeeds(4, OutlierRule::kStudentT, 1.5);
  EXPECT_GE(total.outcome.queries, 20 * 25);
  EXPECT_GE(total.outcome.flagged, 0.5 * total.outcome.queries);
  EXPECT_GE(total.outliers_found, 0.8 * 20 * 4);
  EXPECT_LT(total.outcome.error2_press, 0.6 * total.outcome.error2_plain);
}

// The thesis' 1.96 compared literally flags smaller errors too (ten noise standard deviations),
// at the price of rejecting ordinary neighbours (see PressRejectsTheNominalShareOfCleanData).
TEST(LlrModelTest, PressWithTheRawThresholdFindsTheThesisOutliersWithKFour) {
  const PressTotals total = RunPressOverSeeds(4, OutlierRule::kRaw, 1.0);
  EXPECT_GE(total.outcome.queries, 20 * 25);
  EXPECT_GE(total.outcome.flagged, 0.75 * total.outcome.queries);
  EXPECT_GE(total.outliers_found, 0.9 * 20 * 4);
  EXPECT_LT(total.outcome.error2_press, 0.6 * total.outcome.error2_plain);
}

// With K = 8 every neighbourhood holding an outlier flags it, and leaving it out narrows the
// interval (nearly always: t_{0.025, K-p} grows as a degree of freedom is spent) and improves
// the answer.
TEST(LlrModelTest, PressFindsEveryOutlierWithKEight) {
  std::vector<int> per_outlier;
  const PressOutcome outcome =
      RunPress(MakeOutlierDataSet(20, 1.0), 8, OutlierRule::kStudentT, &per_outlier);
  EXPECT_GE(outcome.queries, 30);
  EXPECT_EQ(outcome.flagged, outcome.queries);
  EXPECT_GE(outcome.narrower, 0.9 * outcome.queries);
  EXPECT_LT(outcome.error2_press, 0.5 * outcome.error2_plain);
}

// On clean linear data with Gaussian noise each deleted residual is t(K - p - 1) distributed, so
// the default rule rejects 5% of the neighbours (the share 1.96 cuts off a normal), while the raw
// threshold rejects P(|t(3)| > 1.96) = 14.5%. 6000 independent fits of K = 6 in 1-D.
TEST(LlrModelTest, PressRejectsTheNominalShareOfCleanData) {
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> position(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.2);
  constexpr int kFits = 6000, kK = 6;
  int rejected_t = 0, rejected_raw = 0;
  for (int f = 0; f < kFits; ++f) {
    auto memory = MakeMemory(1, 1);
    for (int i = 0; i < kK; ++i) {
      const double x = position(rng);
      MustAdd(*memory, {x}, {1.0 + 2.0 * x + noise(rng)});
    }
    LlrOptions options;
    options.k = kK;
    options.reject_outliers = true;
    const double query = position(rng);
    rejected_t += MustPredict(MakeModel(*memory, options), {query}).outliers.size();
    options.outlier_rule = OutlierRule::kRaw;
    rejected_raw += MustPredict(MakeModel(*memory, options), {query}).outliers.size();
  }
  const double share_t = double(rejected_t) / (kFits * kK);
  const double share_raw = double(rejected_raw) / (kFits * kK);
  EXPECT_NEAR(share_t, 0.05, 0.006);
  EXPECT_NEAR(share_raw, 0.145, 0.012);
}

TEST(LlrModelTest, InvalidQueriesAndOptionsNameTheField) {
  auto memory = MakeMemory(2, 2);
  MustAdd(*memory, {0.0, 0.0}, {0.0, 0.0});
  const LlrModel model = MakeModel(*memory, LlrOptions{});
  EXPECT_THAT(model.Predict(std::vector<double>{1.0}).status().message(),
              HasSubstr("query: has 1 values, expected 2"));
  EXPECT_THAT(model.Predict(std::vector<double>{1.0, std::nan("")}).status().message(),
              HasSubstr("query[1]: must be finite"));

  auto invalid = [&](auto mutate, const std::string& message) {
    LlrOptions options;
    mutate(options);
    const absl::StatusOr<LlrModel> m = LlrModel::Create(*memory, options);
    EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << message;
    EXPECT_THAT(m.status().message(), HasSubstr(message));
  };
  invalid([](LlrOptions& o) { o.k = 2; }, "k: must be in [3, 4096], got 2");
  invalid([](LlrOptions& o) { o.confidence = 1.0; }, "confidence: must be in (0, 1)");
  invalid([](LlrOptions& o) { o.interval_limit = {1.0}; }, "interval_limit: has 1 values");
  invalid([](LlrOptions& o) { o.interval_limit = {1.0, -1.0}; }, "interval_limit[1]");
  invalid([](LlrOptions& o) { o.outlier_threshold = 0.0; }, "outlier_threshold");
  invalid(
      [](LlrOptions& o) {
        o.k_selection = KSelection::kLocal;
        o.k_min = 8;
        o.k_max = 4;
      },
      "k_max: must be in [8, 4096], got 4");
  invalid(
      [](LlrOptions& o) {
        o.estimator = Estimator::kMean;
        o.k_selection = KSelection::kLocal;
      },
      "k_selection");
  invalid(
      [](LlrOptions& o) {
        o.estimator = Estimator::kNearest;
        o.reject_outliers = true;
      },
      "reject_outliers");
  invalid(
      [](LlrOptions& o) {
        o.periodic_outputs = {{2, 1.0, -1}};
      },
      "periodic_outputs[0].output: must be in [0, 1], got 2");
  invalid([](LlrOptions& o) { o.periodic_outputs = {{0, 0.0, -1}}; }, "periodic_outputs[0].period");
  invalid(
      [](LlrOptions& o) {
        o.periodic_outputs = {{0, 1.0, 2}};
      },
      "periodic_outputs[0].reference_input");
  invalid(
      [](LlrOptions& o) {
        o.periodic_outputs = {{0, 1.0, -1}, {0, 1.0, -1}};
      },
      "periodic_outputs[1].output: output 0 is listed twice");
}

}  // namespace
}  // namespace dynamem
