// TileCoder: tile coding of thesis Section 4-2-3 (Sutton & Barto Sec. 9.5.4): num_tilings grids
// over the state box, each displaced by its own offset, so a state activates one tile per
// tiling and neighbouring states share most tiles. Dimensions may be periodic (the grid wraps:
// an angle just below pi shares tiles with one just above -pi). Tile indices are dense (tiling,
// tile) numbers or, for high-dimensional states, hashed into a table of hash_size entries.
// Immutable after Create; Project is const and thread-safe.
//
// Each tiling has tiles[d] tiles of width (upper - lower) / tiles[d] along dimension d. A tiling
// displaced by o in [0, width) covers [lower - o, upper - o + width): a non-periodic dimension
// needs tiles[d] + 1 tiles to cover the box for every offset, a periodic one needs exactly
// tiles[d]. States outside a non-periodic dimension's bounds use its edge tiles.
#ifndef DYNAMEM_CORE_APPROX_TILE_CODER_H_
#define DYNAMEM_CORE_APPROX_TILE_CODER_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/approx/projector.h"

namespace dynamem {

enum class TileDisplacement {
  // Per tiling and dimension, an offset drawn uniformly in [0, width) from `seed` (the thesis).
  kRandom,
  // Sutton's uniform displacement: tiling t is offset by (t * (2d + 1) mod n) / n tile widths
  // along dimension d (n = num_tilings), the asymmetric vector (1, 3, 5, ...) that avoids the
  // diagonal artefacts of offsetting every dimension equally.
  kUniform,
};

struct TileCoderOptions {
  // The most tiles along one dimension: a tile coordinate (up to tiles + 1) stays an int.
  static constexpr int kMaxTiles = 1 << 30;

  // The state box, one entry per dimension: required, lower[d] < upper[d], both finite, and so
  // are upper[d] - lower[d] and tiles[d] / (upper[d] - lower[d]).
  std::vector<double> lower;
  std::vector<double> upper;
  // Tiles per dimension over [lower, upper] in each tiling: required, one entry in
  // [1, kMaxTiles] per dimension. The thesis uses 30 x 30 over (theta, omega).
  std::vector<int> tiles;
  // Periodic dimensions (period upper - lower); empty means none.
  std::vector<bool> periodic;
  // Number of tilings. Default 20 (thesis). >= 1.
  int num_tilings = 20;
  TileDisplacement displacement = TileDisplacement::kRandom;
  // Seed of the random displacements; the same seed gives the same tilings.
  uint64_t seed = 1;
  // 0: dense indices (num_tilings times the tiles of one tiling must stay below 2^32). > 0: the
  // (tiling, tile) coordinates are hashed into [0, hash_size), for states whose dense grid would
  // not fit in memory; distinct tiles may then collide.
  uint32_t hash_size = 0;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class TileCoder final : public Projector {
 public:
  static absl::StatusOr<std::unique_ptr<TileCoder>> Create(const TileCoderOptions& options);

  int state_dim() const override { return dim_; }
  int num_active() const override { return options_.num_tilings; }
  uint32_t num_features() const override { return num_features_; }
  void Project(absl::Span<const double> state, absl::Span<uint32_t> active) const override;

  // The offsets of `tiling` in units of tile widths, each in [0, 1): tiling t covers dimension d
  // from lower[d] - offset[d] * width[d].
  absl::Span<const double> offsets(int tiling) const;
  // Tile width along dimension d.
  double width(int d) const { return width_[d]; }
  const TileCoderOptions& options() const { return options_; }

 private:
  explicit TileCoder(const TileCoderOptions& options);

  TileCoderOptions options_;
  int dim_;
  std::vector<double> width_;
  std::vector<double> inv_width_;
  std::vector<int> extent_;        // tiles along each dimension of one tiling
  std::vector<uint32_t> stride_;   // dense index strides within a tiling
  std::vector<double> offsets_;    // num_tilings x dim, in tile widths
  std::vector<bool> periodic_;     // one flag per dimension
  uint32_t tiles_per_tiling_ = 0;  // dense only
  uint32_t num_features_ = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_APPROX_TILE_CODER_H_
