#include "core/rl/tile_coded_q.h"

#include <utility>

namespace dynamem {

absl::StatusOr<std::unique_ptr<LinearQFunction>> MakeTileCodedQ(const Task& task,
                                                                const TileCodedQOptions& options) {
  const StateSpace& space = task.state_space();
  TileCoderOptions coder;
  coder.lower = space.lower;
  coder.upper = space.upper;
  coder.periodic = space.periodic;
  coder.tiles = options.tiles.empty() ? std::vector<int>(space.dim(), 30) : options.tiles;
  coder.num_tilings = options.num_tilings;
  coder.displacement = options.displacement;
  coder.hash_size = options.hash_size;
  coder.seed = options.seed;
  absl::StatusOr<std::unique_ptr<TileCoder>> projector = TileCoder::Create(coder);
  if (!projector.ok()) return projector.status();
  LinearQOptions q;
  q.num_actions = task.num_actions();
  q.init_low = options.init_low;
  q.init_high = options.init_high;
  q.seed = options.seed + 1;
  return LinearQFunction::Create(*std::move(projector), q);
}

}  // namespace dynamem
