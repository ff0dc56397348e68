// LinearQFunction: Q(s, a) as the mean of the weights of s's active features, one weight set per
// discrete action, over any Projector (a TileCoder for the thesis' Section 4-2-3). Owns the
// projector and the weights; not thread-safe (Update and RestoreWeights mutate; const methods may
// run concurrently).
//
// How the thesis' alpha = 0.8 maps onto tile weights: Q(s, a) is the MEAN of the n active weights
// and Update adds alpha * delta to each of them, so Q(s, a) itself moves by exactly alpha * delta
// (80% of the way to the target, alpha's tabular meaning) and a neighbour sharing k of the n
// tiles moves by (k / n) alpha delta. Sutton's convention, Q as the SUM of the weights with the
// step alpha / n per weight, is the same update: with w_sum = w_mean / n every Q value, every
// change and every policy are identical. The two differ only in what "weights initialised in
// [0, 1]" means; with the mean, Q starts in [0, 1] (about 0.5 +- 0.065 over 20 tilings), with
// the sum it would start near n / 2 = 10. The thesis initialises the tiles, not Q, in [0, 1]
// and does not say which convention it used; we take the mean so that Q's initial values stay
// in the stated interval. Per active feature the step is therefore alpha * delta, undivided; in
// Sutton's sum convention that is alpha / num_tilings per weight. (With hashing, two tilings of
// one state may share a weight; the step of Q(s, a) is then larger than alpha * delta, in
// proportion to the collisions.)
#ifndef DYNAMEM_CORE_APPROX_LINEAR_Q_FUNCTION_H_
#define DYNAMEM_CORE_APPROX_LINEAR_Q_FUNCTION_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/approx/projector.h"
#include "core/approx/q_function.h"

namespace dynamem {

struct LinearQOptions {
  // Number of discrete actions: required, >= 1.
  int num_actions = 0;
  // Every weight starts uniformly in [init_low, init_high] (equal bounds: a constant start).
  // Defaults 0 and 1 (thesis). Finite, init_low <= init_high.
  double init_low = 0.0;
  double init_high = 1.0;
  // Seed of the initial weights.
  uint64_t seed = 1;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class LinearQFunction final : public QFunction {
 public:
  // The most weights (num_features x num_actions) Create allocates: 2^28 doubles, 2 GiB, so a
  // mistaken hash_size is an error, not a std::bad_alloc (the server caps sessions lower).
  static constexpr uint64_t kMaxWeights = uint64_t{1} << 28;

  // INVALID_ARGUMENT on invalid options, a null projector, or a weight table over kMaxWeights.
  static absl::StatusOr<std::unique_ptr<LinearQFunction>> Create(
      std::unique_ptr<Projector> projector, const LinearQOptions& options);

  int state_dim() const override { return projector_->state_dim(); }
  int num_actions() const override { return num_actions_; }
  void Encode(absl::Span<const double> state, Features* features) const override;
  double Value(const Features& features, int action) const override;
  void Values(const Features& features, absl::Span<double> values) const override;
  double Update(const Features& features, int action, double target, double alpha) override;
  int64_t refused_updates() const override { return refused_updates_; }
  // The bytes: the kind "LinearQFunction", num_features (u64), num_actions and num_active (u32),
  // then every weight feature-major. RestoreWeights checks the three sizes (INVALID_ARGUMENT)
  // and that every weight is finite (DATA_LOSS otherwise); the tile layout itself (bounds,
  // displacements) is not in the bytes, so restore into a function built from the same options.
  void SaveWeights(std::string* out) const override;
  size_t SavedWeightsSize() const override;
  absl::Status RestoreWeights(absl::string_view bytes) override;

  // The weight of (feature, action).
  double weight(uint32_t feature, int action) const {
    return weights_[static_cast<size_t>(feature) * num_actions_ + action];
  }
  const Projector& projector() const { return *projector_; }

 private:
  LinearQFunction(std::unique_ptr<Projector> projector, const LinearQOptions& options);

  std::unique_ptr<Projector> projector_;
  int num_actions_;
  double inv_active_;  // 1 / num_active
  double max_weight_;  // the largest |weight| an update may leave: DBL_MAX / num_active
  // Feature-major (the actions of one feature are adjacent): Values reads one cache line per
  // active feature.
  std::vector<double> weights_;
  int64_t refused_updates_ = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_APPROX_LINEAR_Q_FUNCTION_H_
