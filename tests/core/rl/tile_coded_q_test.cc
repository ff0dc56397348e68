// TileCodedQWeights against the weights of the value function MakeTileCodedQ builds, and the
// closed form of the dense count.
#include "core/rl/tile_coded_q.h"

#include <memory>
#include <vector>

#include "core/approx/linear_q_function.h"
#include "core/sim/pendulum.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

uint64_t BuiltWeights(const Task& task, const TileCodedQOptions& options) {
  const std::unique_ptr<LinearQFunction> q = *MakeTileCodedQ(task, options);
  return uint64_t{q->projector().num_features()} * static_cast<uint64_t>(q->num_actions());
}

TEST(TileCodedQWeightsTest, CountsWhatMakeTileCodedQAllocates) {
  const PendulumTask pendulum = *PendulumTask::Create();
  TileCodedQOptions dense;
  TileCodedQOptions coarse;
  coarse.tiles = {7, 11};
  coarse.num_tilings = 3;
  TileCodedQOptions hashed;
  hashed.hash_size = 4099;
  for (const TileCodedQOptions& options : {dense, coarse, hashed}) {
    const absl::StatusOr<uint64_t> weights = TileCodedQWeights(pendulum, options);
    ASSERT_TRUE(weights.ok()) << weights.status();
    EXPECT_EQ(*weights, BuiltWeights(pendulum, options));
  }
  // Hashed: hash_size weights per action; never fewer than one tile per tiling when dense.
  EXPECT_EQ(*TileCodedQWeights(pendulum, hashed),
            uint64_t{4099} * static_cast<uint64_t>(pendulum.num_actions()));
  EXPECT_GE(*TileCodedQWeights(pendulum, coarse),
            uint64_t{3 * 7 * 11} * static_cast<uint64_t>(pendulum.num_actions()));
}

TEST(TileCodedQWeightsTest, RefusesWhatMakeTileCodedQRefuses) {
  const PendulumTask pendulum = *PendulumTask::Create();
  TileCodedQOptions bad;
  bad.tiles = {30};  // one entry for a two-dimensional state
  const absl::StatusOr<uint64_t> weights = TileCodedQWeights(pendulum, bad);
  ASSERT_FALSE(weights.ok());
  EXPECT_EQ(weights.status(), MakeTileCodedQ(pendulum, bad).status());
}

}  // namespace
}  // namespace dynamem
