#include "core/rl/tile_coded_q.h"

#include <utility>

namespace dynamem {

namespace {

TileCoderOptions CoderOptions(const Task& task, const TileCodedQOptions& options) {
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
  return coder;
}

}  // namespace

absl::StatusOr<uint64_t> TileCodedQWeights(const Task& task, const TileCodedQOptions& options) {
  absl::StatusOr<std::unique_ptr<TileCoder>> projector =
      TileCoder::Create(CoderOptions(task, options));
  if (!projector.ok()) return projector.status();
  return uint64_t{(*projector)->num_features()} * static_cast<uint64_t>(task.num_actions());
}

absl::StatusOr<std::unique_ptr<LinearQFunction>> MakeTileCodedQ(const Task& task,
                                                                const TileCodedQOptions& options) {
  absl::StatusOr<std::unique_ptr<TileCoder>> projector =
      TileCoder::Create(CoderOptions(task, options));
  if (!projector.ok()) return projector.status();
  LinearQOptions q;
  q.num_actions = task.num_actions();
  q.init_low = options.init_low;
  q.init_high = options.init_high;
  q.seed = options.seed + 1;
  return LinearQFunction::Create(*std::move(projector), q);
}

}  // namespace dynamem
