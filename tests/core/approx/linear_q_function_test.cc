#include "core/approx/linear_q_function.h"

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/approx/tile_coder.h"
#include "core/util/checkpoint_codec.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

std::unique_ptr<TileCoder> PendulumCoder(uint64_t seed = 1) {
  TileCoderOptions options;
  options.lower = {-M_PI, -10.0 * M_PI};
  options.upper = {M_PI, 10.0 * M_PI};
  options.tiles = {30, 30};
  options.periodic = {true, false};
  options.seed = seed;
  absl::StatusOr<std::unique_ptr<TileCoder>> coder = TileCoder::Create(options);
  EXPECT_TRUE(coder.ok()) << coder.status();
  return *std::move(coder);
}

std::unique_ptr<LinearQFunction> MakeQ(const LinearQOptions& options) {
  absl::StatusOr<std::unique_ptr<LinearQFunction>> q =
      LinearQFunction::Create(PendulumCoder(), options);
  EXPECT_TRUE(q.ok()) << q.status();
  return *std::move(q);
}

TEST(LinearQFunctionTest, UpdateMovesQByAlphaDeltaAndNeighboursBySharedFraction) {
  LinearQOptions options;
  options.num_actions = 3;
  options.init_low = options.init_high = 0.5;
  std::unique_ptr<LinearQFunction> q = MakeQ(options);
  Features s, neighbour;
  q->Encode(std::vector<double>{1.0, 2.0}, &s);
  q->Encode(std::vector<double>{1.05, 2.0}, &neighbour);
  int shared = 0;
  for (size_t t = 0; t < s.size(); ++t) shared += s[t] == neighbour[t];
  ASSERT_GT(shared, 0);
  ASSERT_LT(shared, 20);
  EXPECT_DOUBLE_EQ(q->Value(s, 1), 0.5);
  // Target 10, alpha 0.8: delta = 9.5, Q(s, 1) = 0.5 + 0.8 * 9.5 = 8.1; each active weight
  // 0.5 + 7.6 = 8.1; the neighbour moves by (shared / 20) * 7.6; other actions stay at 0.5.
  EXPECT_DOUBLE_EQ(q->Update(s, 1, 10.0, 0.8), 9.5);
  EXPECT_NEAR(q->Value(s, 1), 8.1, 1e-12);
  for (uint32_t f : s) EXPECT_NEAR(q->weight(f, 1), 8.1, 1e-12);
  EXPECT_NEAR(q->Value(neighbour, 1), 0.5 + shared / 20.0 * 7.6, 1e-12);
  EXPECT_DOUBLE_EQ(q->Value(s, 0), 0.5);
  EXPECT_DOUBLE_EQ(q->Value(s, 2), 0.5);
  // A second update from the new value: delta = 10 - 8.1 = 1.9, Q = 8.1 + 0.8 * 1.9 = 9.62.
  EXPECT_NEAR(q->Update(s, 1, 10.0, 0.8), 1.9, 1e-12);
  EXPECT_NEAR(q->Value(s, 1), 9.62, 1e-12);
}

TEST(LinearQFunctionTest, ValuesAgreeWithValueAndInitialWeightsLieInTheirRange) {
  LinearQOptions options;
  options.num_actions = 3;
  std::unique_ptr<LinearQFunction> q = MakeQ(options);
  for (uint32_t f = 0; f < q->projector().num_features(); f += 97) {
    for (int a = 0; a < 3; ++a) {
      EXPECT_GE(q->weight(f, a), 0.0);
      EXPECT_LE(q->weight(f, a), 1.0);
    }
  }
  Features s;
  q->Encode(std::vector<double>{-2.0, 7.0}, &s);
  std::vector<double> values(3);
  q->Values(s, absl::MakeSpan(values));
  double mean = 0.0;
  for (int a = 0; a < 3; ++a) {
    double expected = 0.0;
    for (uint32_t f : s) expected += q->weight(f, a) / 20.0;
    EXPECT_NEAR(values[a], expected, 1e-12);
    EXPECT_DOUBLE_EQ(values[a], q->Value(s, a));
    mean += values[a] / 3.0;
  }
  // The mean of 20 uniform [0, 1] weights: 0.5 with standard deviation 0.065.
  EXPECT_NEAR(mean, 0.5, 0.2);
  // Same seed, same weights; another seed, others.
  std::unique_ptr<LinearQFunction> same = MakeQ(options);
  options.seed = 2;
  std::unique_ptr<LinearQFunction> other = MakeQ(options);
  EXPECT_EQ(same->Value(s, 0), q->Value(s, 0));
  EXPECT_NE(other->Value(s, 0), q->Value(s, 0));
}

TEST(LinearQFunctionTest, CreateValidates) {
  LinearQOptions options;
  EXPECT_NE(
      LinearQFunction::Create(PendulumCoder(), options).status().message().find("num_actions"),
      std::string::npos);
  options.num_actions = 3;
  options.init_low = 2.0;
  EXPECT_NE(LinearQFunction::Create(PendulumCoder(), options).status().message().find("init_low"),
            std::string::npos);
  options.init_low = 0.0;
  EXPECT_FALSE(LinearQFunction::Create(nullptr, options).ok());
}

// A weight table too large to allocate (2^32 - 1 hashed features x 3 actions, ~100 GB) is an
// INVALID_ARGUMENT naming the sizes, not a std::bad_alloc escaping Create.
TEST(LinearQFunctionTest, CreateRefusesAWeightTableOverTheCap) {
  TileCoderOptions coder;
  coder.lower = {0.0, 0.0};
  coder.upper = {1.0, 1.0};
  coder.tiles = {10, 10};
  coder.hash_size = std::numeric_limits<uint32_t>::max();
  LinearQOptions options;
  options.num_actions = 3;
  absl::StatusOr<std::unique_ptr<LinearQFunction>> q =
      LinearQFunction::Create(*TileCoder::Create(coder), options);
  EXPECT_EQ(q.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(q.status().message().find("num_features"), std::string::npos) << q.status();
  EXPECT_NE(q.status().message().find("num_actions"), std::string::npos) << q.status();
  // Just over the cap (a table at the cap, 2 GiB, is not built here).
  coder.hash_size = LinearQFunction::kMaxWeights / 4 + 1;
  options.num_actions = 4;
  q = LinearQFunction::Create(*TileCoder::Create(coder), options);
  EXPECT_EQ(q.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(LinearQFunctionTest, WeightsRoundTripExactly) {
  LinearQOptions options;
  options.num_actions = 3;
  std::unique_ptr<LinearQFunction> q = MakeQ(options);
  Features f;
  q->Encode(std::vector<double>{1.0, 2.0}, &f);
  q->Update(f, 1, 1.0 / 3.0, 0.8);
  q->Update(f, 2, -1e-300, 0.8);  // a subnormal step
  std::string bytes;
  q->SaveWeights(&bytes);
  options.seed = 2;
  std::unique_ptr<LinearQFunction> other = MakeQ(options);
  ASSERT_TRUE(other->RestoreWeights(bytes).ok());
  for (uint32_t feature = 0; feature < q->projector().num_features(); ++feature) {
    for (int a = 0; a < 3; ++a) {
      ASSERT_EQ(other->weight(feature, a), q->weight(feature, a)) << feature << " " << a;
    }
  }
  std::string again;
  other->SaveWeights(&again);
  EXPECT_TRUE(again == bytes);
}

std::unique_ptr<LinearQFunction> SmallQ(int num_actions, int tiles) {
  TileCoderOptions coder;
  coder.lower = {0.0};
  coder.upper = {1.0};
  coder.tiles = {tiles};
  coder.num_tilings = 2;
  LinearQOptions options;
  options.num_actions = num_actions;
  absl::StatusOr<std::unique_ptr<LinearQFunction>> q =
      LinearQFunction::Create(*TileCoder::Create(coder), options);
  EXPECT_TRUE(q.ok()) << q.status();
  return *std::move(q);
}

TEST(LinearQFunctionTest, RestoreWeightsRejectsOtherSizesAndDamageAndChangesNothing) {
  std::unique_ptr<LinearQFunction> q = SmallQ(2, 3);
  std::string original;
  q->SaveWeights(&original);
  const auto unchanged = [&q, &original] {
    std::string now;
    q->SaveWeights(&now);
    return now == original;
  };
  std::string bytes;
  SmallQ(3, 3)->SaveWeights(&bytes);
  absl::Status s = q->RestoreWeights(bytes);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("num_actions 3"), std::string::npos) << s;
  bytes.clear();
  SmallQ(2, 4)->SaveWeights(&bytes);
  s = q->RestoreWeights(bytes);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("num_features"), std::string::npos) << s;
  EXPECT_EQ(q->RestoreWeights(std::string("\x05\0\0\0\0\0\0\0Other", 13)).code(),
            absl::StatusCode::kInvalidArgument);
  for (size_t n = 0; n < original.size(); ++n) {
    EXPECT_EQ(q->RestoreWeights(absl::string_view(original).substr(0, n)).code(),
              absl::StatusCode::kDataLoss)
        << n;
  }
  EXPECT_EQ(q->RestoreWeights(original + "x").code(), absl::StatusCode::kDataLoss);
  std::string not_finite = original;
  std::string nan_bits;
  CheckpointWriter(&nan_bits).PutDouble(NAN);
  not_finite.replace(not_finite.size() - 8, 8, nan_bits);
  s = q->RestoreWeights(not_finite);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(s.message().find("not finite"), std::string::npos) << s;
  EXPECT_TRUE(unchanged());
}

}  // namespace
}  // namespace dynamem
