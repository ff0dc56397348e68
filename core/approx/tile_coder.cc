#include "core/approx/tile_coder.h"

#include <cassert>
#include <cmath>
#include <limits>
#include <random>

#include "absl/strings/str_cat.h"

namespace dynamem {
namespace {

// The splitmix64 finaliser: a cheap bijective mix whose output bits all depend on every input
// bit, so neighbouring tile coordinates land far apart in the hashed table.
uint64_t Mix(uint64_t x) {
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ULL;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebULL;
  x ^= x >> 31;
  return x;
}

}  // namespace

absl::Status TileCoderOptions::Validate() const {
  if (lower.empty() || lower.size() != upper.size() || tiles.size() != lower.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "TileCoderOptions.lower, .upper and .tiles must have the same length >= 1, got ",
        lower.size(), ", ", upper.size(), " and ", tiles.size()));
  }
  if (!periodic.empty() && periodic.size() != lower.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("TileCoderOptions.periodic must be empty or have ", lower.size(),
                     " entries, got ", periodic.size()));
  }
  uint64_t per_tiling = 1;
  for (size_t d = 0; d < lower.size(); ++d) {
    if (!std::isfinite(lower[d]) || !std::isfinite(upper[d]) || !(lower[d] < upper[d])) {
      return absl::InvalidArgumentError(absl::StrCat("TileCoderOptions.lower[", d, "] < upper[", d,
                                                     "] must hold with both finite, got ", lower[d],
                                                     " and ", upper[d]));
    }
    if (tiles[d] < 1 || tiles[d] > kMaxTiles) {
      return absl::InvalidArgumentError(
          absl::StrCat("TileCoderOptions.tiles[", d, "] must be in [1, 2^30], got ", tiles[d]));
    }
    // Project scales a state by tiles / (upper - lower): an infinite width makes that 0 and an
    // overflowing inverse infinite, and either turns a tile coordinate into NaN.
    const double span = upper[d] - lower[d];
    if (!std::isfinite(span)) {
      return absl::InvalidArgumentError(absl::StrCat("TileCoderOptions.upper[", d, "] - lower[", d,
                                                     "] must be finite, got ", lower[d], " and ",
                                                     upper[d]));
    }
    if (!std::isfinite(tiles[d] / span)) {
      return absl::InvalidArgumentError(
          absl::StrCat("TileCoderOptions.tiles[", d, "] / (upper[", d, "] - lower[", d,
                       "]) (the inverse tile width) must be finite, got ", tiles[d], " / ", span));
    }
    const bool wraps = !periodic.empty() && periodic[d];
    per_tiling *= static_cast<uint64_t>(tiles[d]) + (wraps ? 0 : 1);
    if (per_tiling > std::numeric_limits<uint32_t>::max()) per_tiling = 0;  // overflow marker
    if (per_tiling == 0) break;
  }
  if (num_tilings < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("TileCoderOptions.num_tilings must be >= 1, got ", num_tilings));
  }
  if (hash_size == 0 &&
      (per_tiling == 0 || per_tiling * num_tilings > std::numeric_limits<uint32_t>::max())) {
    return absl::InvalidArgumentError(
        "TileCoderOptions.hash_size: the dense tile grid has 2^32 or more tiles; set hash_size "
        "> 0 to hash the tiles into a table");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<TileCoder>> TileCoder::Create(const TileCoderOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return std::unique_ptr<TileCoder>(new TileCoder(options));
}

TileCoder::TileCoder(const TileCoderOptions& options)
    : options_(options), dim_(static_cast<int>(options.lower.size())) {
  width_.resize(dim_);
  inv_width_.resize(dim_);
  extent_.resize(dim_);
  stride_.resize(dim_);
  periodic_.resize(dim_);
  uint32_t stride = 1;
  for (int d = 0; d < dim_; ++d) {
    periodic_[d] = !options.periodic.empty() && options.periodic[d];
    width_[d] = (options.upper[d] - options.lower[d]) / options.tiles[d];
    inv_width_[d] = options.tiles[d] / (options.upper[d] - options.lower[d]);
    extent_[d] = options.tiles[d] + (periodic_[d] ? 0 : 1);
    stride_[d] = stride;
    if (options.hash_size == 0) stride *= static_cast<uint32_t>(extent_[d]);
  }
  tiles_per_tiling_ = stride;
  num_features_ = options.hash_size > 0
                      ? options.hash_size
                      : tiles_per_tiling_ * static_cast<uint32_t>(options.num_tilings);

  offsets_.resize(static_cast<size_t>(options.num_tilings) * dim_);
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int t = 0; t < options.num_tilings; ++t) {
    for (int d = 0; d < dim_; ++d) {
      offsets_[static_cast<size_t>(t) * dim_ + d] =
          options.displacement == TileDisplacement::kRandom
              ? unit(rng)
              : static_cast<double>((static_cast<int64_t>(t) * (2 * d + 1)) % options.num_tilings) /
                    options.num_tilings;
    }
  }
}

absl::Span<const double> TileCoder::offsets(int tiling) const {
  assert(tiling >= 0 && tiling < options_.num_tilings);
  return absl::MakeConstSpan(offsets_).subspan(static_cast<size_t>(tiling) * dim_, dim_);
}

void TileCoder::Project(absl::Span<const double> state, absl::Span<uint32_t> active) const {
  assert(static_cast<int>(state.size()) == dim_);
  assert(static_cast<int>(active.size()) == options_.num_tilings);
  // The state in tile widths from the lower bound, computed once for all tilings: periodic
  // dimensions wrapped into [0, tiles), the others clamped to [0, tiles].
  constexpr int kInlineDims = 16;
  double inline_u[kInlineDims];
  std::vector<double> heap_u;
  double* u = inline_u;
  if (dim_ > kInlineDims) {
    heap_u.resize(dim_);
    u = heap_u.data();
  }
  for (int d = 0; d < dim_; ++d) {
    const double n = options_.tiles[d];
    double v = (state[d] - options_.lower[d]) * inv_width_[d];
    if (periodic_[d]) {
      if (!std::isfinite(v)) {
        // A finite state so far out that the product overflows (an angle of 1e308): wrap it in
        // state units first, where fmod is exact, else fmod(inf) below is NaN and the cast UB.
        const double period = options_.upper[d] - options_.lower[d];
        v = (std::fmod(state[d], period) - std::fmod(options_.lower[d], period)) * inv_width_[d];
      }
      if (v < 0.0 || v >= n) {
        v = std::fmod(v, n);
        if (v < 0.0) v += n;
        if (v >= n) v = 0.0;  // a tiny negative remainder plus n rounds to n
      }
    } else {
      v = v < 0.0 ? 0.0 : (v > n ? n : v);
    }
    u[d] = v;
  }
  const double* offset = offsets_.data();
  for (int t = 0; t < options_.num_tilings; ++t, offset += dim_) {
    if (options_.hash_size == 0) {
      uint32_t index = static_cast<uint32_t>(t) * tiles_per_tiling_;
      for (int d = 0; d < dim_; ++d) {
        int c = static_cast<int>(u[d] + offset[d]);  // u + offset >= 0: truncation is floor
        if (c >= extent_[d]) c -= periodic_[d] ? extent_[d] : 1;
        index += static_cast<uint32_t>(c) * stride_[d];
      }
      active[t] = index;
    } else {
      uint64_t h = Mix(static_cast<uint64_t>(t) + 1);
      for (int d = 0; d < dim_; ++d) {
        int c = static_cast<int>(u[d] + offset[d]);
        if (c >= extent_[d]) c -= periodic_[d] ? extent_[d] : 1;
        h = Mix(h ^ (static_cast<uint64_t>(c) + 0x9e3779b97f4a7c15ULL * (d + 1)));
      }
      active[t] = static_cast<uint32_t>(h % options_.hash_size);
    }
  }
}

}  // namespace dynamem
