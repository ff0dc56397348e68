#include "core/approx/tile_coder.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <set>
#include <vector>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

TileCoderOptions Pendulum(TileDisplacement displacement = TileDisplacement::kRandom) {
  TileCoderOptions options;
  options.lower = {-M_PI, -10.0 * M_PI};
  options.upper = {M_PI, 10.0 * M_PI};
  options.tiles = {30, 30};
  options.periodic = {true, false};
  options.displacement = displacement;
  return options;
}

std::unique_ptr<TileCoder> Make(const TileCoderOptions& options) {
  absl::StatusOr<std::unique_ptr<TileCoder>> coder = TileCoder::Create(options);
  EXPECT_TRUE(coder.ok()) << coder.status();
  return *std::move(coder);
}

std::vector<uint32_t> Project(const TileCoder& coder, const std::vector<double>& state) {
  std::vector<uint32_t> active(coder.num_active());
  coder.Project(state, absl::MakeSpan(active));
  return active;
}

int Shared(const std::vector<uint32_t>& a, const std::vector<uint32_t>& b) {
  int shared = 0;
  for (size_t t = 0; t < a.size(); ++t) shared += a[t] == b[t];
  return shared;
}

// Independent reference: does the dense tile `index` of tiling t contain `state`? Decodes the
// index into per-dimension tile coordinates and checks the tile's interval directly.
bool TileContains(const TileCoder& coder, int t, uint32_t index, const std::vector<double>& x) {
  const TileCoderOptions& o = coder.options();
  const int dims = static_cast<int>(o.lower.size());
  uint32_t per_tiling = 1;
  std::vector<int> extent(dims);
  for (int d = 0; d < dims; ++d) {
    extent[d] = o.tiles[d] + (o.periodic[d] ? 0 : 1);
    per_tiling *= extent[d];
  }
  if (index / per_tiling != static_cast<uint32_t>(t)) return false;
  uint32_t rest = index % per_tiling;
  for (int d = 0; d < dims; ++d) {
    const int c = static_cast<int>(rest % extent[d]);
    rest /= extent[d];
    const double w = (o.upper[d] - o.lower[d]) / o.tiles[d];
    const double start = o.lower[d] - coder.offsets(t)[d] * w + c * w;
    double v = x[d] - start;
    if (o.periodic[d]) {
      // The distance from the tile's start along the circle, in [0, period).
      const double period = o.upper[d] - o.lower[d];
      v -= period * std::floor(v / period);
      if (v > period - 1e-9) v -= period;  // just below the start, within rounding
    }
    if (v < -1e-9 || v >= w + 1e-9) return false;
  }
  return true;
}

TEST(TileCoderTest, EveryStateActivatesOneTilePerTilingThatContainsIt) {
  for (TileDisplacement displacement : {TileDisplacement::kRandom, TileDisplacement::kUniform}) {
    const std::unique_ptr<TileCoder> coder = Make(Pendulum(displacement));
    EXPECT_EQ(coder->num_features(), 20u * 30u * 31u);
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> theta(-M_PI, M_PI), omega(-10.0 * M_PI, 10.0 * M_PI);
    std::vector<std::vector<double>> states = {{-M_PI, -10.0 * M_PI},
                                               {-M_PI, 10.0 * M_PI},
                                               {M_PI, 10.0 * M_PI},
                                               {std::nextafter(M_PI, 0.0), 0.0},
                                               {0.0, 0.0}};
    for (int i = 0; i < 2000; ++i) states.push_back({theta(rng), omega(rng)});
    for (const std::vector<double>& x : states) {
      const std::vector<uint32_t> active = Project(*coder, x);
      for (int t = 0; t < coder->num_active(); ++t) {
        ASSERT_LT(active[t], coder->num_features());
        EXPECT_TRUE(TileContains(*coder, t, active[t], x))
            << "tiling " << t << " state " << x[0] << ", " << x[1];
      }
    }
  }
}

TEST(TileCoderTest, NeighboursShareMostTilesAndDistantStatesNone) {
  const std::unique_ptr<TileCoder> coder = Make(Pendulum());
  const double w_theta = coder->width(0);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> theta(-3.0, 3.0), omega(-30.0, 25.0);
  int shared = 0;
  const int kStates = 500;
  for (int i = 0; i < kStates; ++i) {
    const std::vector<double> x = {theta(rng), omega(rng)};
    // A tiling separates x from x + 0.1 w with probability 0.1 (its boundary falls between).
    shared += Shared(Project(*coder, x), Project(*coder, {x[0] + 0.1 * w_theta, x[1]}));
    // Two tile widths apart along omega: no tile in common.
    EXPECT_EQ(Shared(Project(*coder, x), Project(*coder, {x[0], x[1] + 2.0 * coder->width(1)})), 0);
  }
  // Expected 18 of 20; the binomial's standard deviation over 500 states is 0.06.
  EXPECT_NEAR(static_cast<double>(shared) / kStates, 18.0, 0.3);
}

TEST(TileCoderTest, UniformDisplacementSharesExactlyTheExpectedTiles) {
  TileCoderOptions options;
  options.lower = {0.0};
  options.upper = {10.0};
  options.tiles = {10};
  options.num_tilings = 4;
  options.displacement = TileDisplacement::kUniform;
  const std::unique_ptr<TileCoder> coder = Make(options);
  for (int t = 0; t < 4; ++t) EXPECT_DOUBLE_EQ(coder->offsets(t)[0], t / 4.0);
  // Offsets 0, 1/4, 1/2, 3/4 of a width: tiling boundaries every quarter width. From 3.1 to 3.6
  // the boundaries at 3.25 and 3.5 are crossed: 2 of 4 tilings change.
  EXPECT_EQ(Shared(Project(*coder, {3.1}), Project(*coder, {3.6})), 2);
  EXPECT_EQ(Shared(Project(*coder, {3.1}), Project(*coder, {3.2})), 4);
  // Hand-computed indices: tiling t maps x to floor(x + t / 4) + 11 t.
  EXPECT_EQ(Project(*coder, {3.6}), (std::vector<uint32_t>{3, 11 + 3, 22 + 4, 33 + 4}));
  EXPECT_EQ(Project(*coder, {10.0}), (std::vector<uint32_t>{10, 21, 32, 43}));
  // Out of bounds: the edge tiles.
  EXPECT_EQ(Project(*coder, {-5.0}), Project(*coder, {0.0}));
  EXPECT_EQ(Project(*coder, {15.0}), Project(*coder, {10.0}));
}

TEST(TileCoderTest, RandomDisplacementsAreReproducibleBySeed) {
  TileCoderOptions options = Pendulum();
  options.seed = 42;
  const std::unique_ptr<TileCoder> a = Make(options);
  const std::unique_ptr<TileCoder> b = Make(options);
  options.seed = 43;
  const std::unique_ptr<TileCoder> c = Make(options);
  int differing = 0;
  for (int t = 0; t < 20; ++t) {
    for (int d = 0; d < 2; ++d) {
      EXPECT_EQ(a->offsets(t)[d], b->offsets(t)[d]);
      EXPECT_GE(a->offsets(t)[d], 0.0);
      EXPECT_LT(a->offsets(t)[d], 1.0);
      differing += a->offsets(t)[d] != c->offsets(t)[d];
    }
  }
  EXPECT_EQ(differing, 40);
}

TEST(TileCoderTest, PeriodicDimensionSharesTilesAcrossTheSeam) {
  const std::unique_ptr<TileCoder> periodic = Make(Pendulum());
  TileCoderOptions open_options = Pendulum();
  open_options.periodic = {false, false};
  const std::unique_ptr<TileCoder> open = Make(open_options);
  // pi - 0.001 and -pi + 0.001 are 0.002 rad apart on the circle (1% of a tile).
  const std::vector<double> below = {M_PI - 0.001, 1.0};
  const std::vector<double> above = {-M_PI + 0.001, 1.0};
  EXPECT_GE(Shared(Project(*periodic, below), Project(*periodic, above)), 18);
  EXPECT_EQ(Shared(Project(*open, below), Project(*open, above)), 0);
  // pi itself is -pi.
  EXPECT_EQ(Project(*periodic, {M_PI, 1.0}), Project(*periodic, {-M_PI, 1.0}));
  EXPECT_EQ(Project(*periodic, {M_PI + 0.5, 1.0}), Project(*periodic, {-M_PI + 0.5, 1.0}));
}

// Any finite angle is an angle: one so large that its distance from the lower bound in tile
// widths overflows still lands on the tiles of its wrapped value (it once made NaN tile indices
// that wrote outside the weights, the daemon's Act and Control with theta = DBL_MAX).
TEST(TileCoderTest, HugeFiniteAnglesWrapLikeSmallOnes) {
  const std::unique_ptr<TileCoder> coder = Make(Pendulum());
  const double period = 2 * M_PI;
  for (const double x : {DBL_MAX, -DBL_MAX, 1e308, -1.5e308}) {
    const std::vector<uint32_t> active = Project(*coder, {x, 1.0});
    for (uint32_t f : active) EXPECT_LT(f, coder->num_features()) << x;
    const double wrapped = std::fmod(x, period) - std::fmod(-M_PI, period) - M_PI;
    EXPECT_EQ(active, Project(*coder, {wrapped, 1.0})) << x;
  }
}

TEST(TileCoderTest, HashedIndicesStayInRangeAndKeepNeighbourhoods) {
  TileCoderOptions options;
  options.lower = std::vector<double>(6, -1.0);
  options.upper = std::vector<double>(6, 1.0);
  options.tiles = std::vector<int>(6, 20);  // 21^6 * 20 = 1.7e9 dense tiles
  options.num_tilings = 16;
  options.hash_size = 4093;
  const std::unique_ptr<TileCoder> coder = Make(options);
  EXPECT_EQ(coder->num_features(), 4093u);
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> v(-1.2, 1.2);
  std::set<uint32_t> seen;
  int shared = 0;
  for (int i = 0; i < 1000; ++i) {
    std::vector<double> x(6);
    for (double& xi : x) xi = v(rng);
    const std::vector<uint32_t> active = Project(*coder, x);
    for (uint32_t index : active) {
      ASSERT_LT(index, 4093u);
      seen.insert(index);
    }
    EXPECT_EQ(active, Project(*coder, x));
    std::vector<double> near = x;
    near[3] += 0.001;  // 1% of a tile
    shared += Shared(active, Project(*coder, near));
  }
  EXPECT_GT(seen.size(), 3900u);  // 16000 hashes cover 98% of the table when uniform
  EXPECT_GT(shared, 1000 * 15);
  // Without hashing the dense grid would exceed 32-bit indices.
  options.hash_size = 0;
  options.tiles = std::vector<int>(6, 60);
  EXPECT_NE(TileCoder::Create(options).status().message().find("hash_size"), std::string::npos);
}

TEST(TileCoderTest, OptionsAreValidated) {
  TileCoderOptions options = Pendulum();
  options.tiles = {30, 0};
  EXPECT_NE(TileCoder::Create(options).status().message().find("tiles[1]"), std::string::npos);
  options = Pendulum();
  options.upper[0] = options.lower[0];
  EXPECT_NE(TileCoder::Create(options).status().message().find("lower[0]"), std::string::npos);
  options = Pendulum();
  options.num_tilings = 0;
  EXPECT_NE(TileCoder::Create(options).status().message().find("num_tilings"), std::string::npos);
  options = Pendulum();
  options.periodic = {true};
  EXPECT_NE(TileCoder::Create(options).status().message().find("periodic"), std::string::npos);
}

// Options that used to pass and then break Project: a tile count whose extent (tiles + 1)
// overflows an int, and a box whose width (upper - lower) or inverse tile width is not finite,
// which made a tile index NaN (an undefined cast, an out-of-bounds weight).
TEST(TileCoderTest, RejectsTileCountsAndWidthsProjectCannotHandle) {
  for (uint32_t hash_size : {0u, 4093u}) {
    for (bool periodic : {false, true}) {
      SCOPED_TRACE(hash_size + periodic);
      TileCoderOptions options;
      options.lower = {0.0};
      options.upper = {1.0};
      options.tiles = {std::numeric_limits<int>::max()};
      options.periodic = {periodic};
      options.num_tilings = 1;
      options.hash_size = hash_size;
      absl::Status s = TileCoder::Create(options).status();
      EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
      EXPECT_NE(s.message().find("tiles[0]"), std::string::npos) << s;
      options.tiles = {TileCoderOptions::kMaxTiles};
      EXPECT_TRUE(TileCoder::Create(options).ok());

      options.tiles = {30};
      options.lower = {-1e308};
      options.upper = {1e308};
      s = TileCoder::Create(options).status();
      EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
      EXPECT_NE(s.message().find("upper[0] - lower[0] must be finite"), std::string::npos) << s;

      options.lower = {0.0};
      options.upper = {1e-320};  // a tile width whose inverse overflows
      s = TileCoder::Create(options).status();
      EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
      EXPECT_NE(s.message().find("tiles[0] / (upper[0] - lower[0])"), std::string::npos) << s;
    }
  }
}

}  // namespace
}  // namespace dynamem
