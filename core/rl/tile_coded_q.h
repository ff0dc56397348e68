// MakeTileCodedQ: the value function of thesis Section 4-2-3 for a task: a TileCoder over the
// task's state space (its bounds and periodic dimensions) feeding a LinearQFunction with one
// weight set per discrete action. A factory; the returned function is the caller's. Stateless
// and thread-safe.
#ifndef DYNAMEM_CORE_RL_TILE_CODED_Q_H_
#define DYNAMEM_CORE_RL_TILE_CODED_Q_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "core/approx/linear_q_function.h"
#include "core/approx/tile_coder.h"
#include "core/rl/task.h"

namespace dynamem {

struct TileCodedQOptions {
  // Tiles per state dimension in each tiling; empty means 30 per dimension (thesis: 30 x 30).
  std::vector<int> tiles;
  // Default 20 (thesis).
  int num_tilings = 20;
  TileDisplacement displacement = TileDisplacement::kRandom;
  // 0: dense tiles; > 0: hashed into this many weights per action (see TileCoderOptions).
  uint32_t hash_size = 0;
  // Initial weights uniform in [init_low, init_high]; defaults 0 and 1 (thesis).
  double init_low = 0.0;
  double init_high = 1.0;
  // Seeds the displacements with `seed` and the initial weights with seed + 1, so one number
  // fixes the whole value function of a run.
  uint64_t seed = 1;
};

// INVALID_ARGUMENT (naming the field) when the options do not fit the task.
absl::StatusOr<std::unique_ptr<LinearQFunction>> MakeTileCodedQ(const Task& task,
                                                                const TileCodedQOptions& options);

// The number of weights MakeTileCodedQ(task, options) allocates (features x actions), found
// without allocating them (the tile coder alone is built), so that a caller can refuse a value
// function too large for its memory before it exists. The same errors as MakeTileCodedQ.
absl::StatusOr<uint64_t> TileCodedQWeights(const Task& task, const TileCodedQOptions& options);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_TILE_CODED_Q_H_
