#include "core/approx/linear_q_function.h"

#include <cassert>
#include <cmath>
#include <limits>
#include <random>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "core/util/checkpoint_codec.h"

namespace dynamem {
namespace {

constexpr absl::string_view kWeightsKind = "LinearQFunction";

}  // namespace

absl::Status LinearQOptions::Validate() const {
  if (num_actions < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("LinearQOptions.num_actions must be >= 1, got ", num_actions));
  }
  if (!std::isfinite(init_low) || !std::isfinite(init_high) || init_low > init_high) {
    return absl::InvalidArgumentError(
        absl::StrCat("LinearQOptions.init_low <= init_high must hold with both finite, got ",
                     init_low, " and ", init_high));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<LinearQFunction>> LinearQFunction::Create(
    std::unique_ptr<Projector> projector, const LinearQOptions& options) {
  if (projector == nullptr) {
    return absl::InvalidArgumentError("LinearQFunction::Create: projector must not be null");
  }
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const uint64_t weights = uint64_t{projector->num_features()} * uint64_t(options.num_actions);
  if (weights > kMaxWeights) {
    return absl::InvalidArgumentError(absl::StrCat(
        "LinearQFunction::Create: the projector's num_features (", projector->num_features(),
        ") x LinearQOptions.num_actions (", options.num_actions, ") = ", weights,
        " weights must be at most 2^28 (e.g. a smaller TileCoderOptions.hash_size)"));
  }
  return std::unique_ptr<LinearQFunction>(new LinearQFunction(std::move(projector), options));
}

LinearQFunction::LinearQFunction(std::unique_ptr<Projector> projector,
                                 const LinearQOptions& options)
    : projector_(std::move(projector)),
      num_actions_(options.num_actions),
      inv_active_(1.0 / projector_->num_active()),
      max_weight_(std::numeric_limits<double>::max() / projector_->num_active()),
      weights_(static_cast<size_t>(projector_->num_features()) * options.num_actions) {
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> init(options.init_low, options.init_high);
  for (double& w : weights_)
    w = options.init_low == options.init_high ? options.init_low : init(rng);
}

void LinearQFunction::Encode(absl::Span<const double> state, Features* features) const {
  features->resize(projector_->num_active());
  projector_->Project(state, absl::MakeSpan(*features));
}

double LinearQFunction::Value(const Features& features, int action) const {
  assert(action >= 0 && action < num_actions_);
  double sum = 0.0;
  for (uint32_t f : features) sum += weights_[static_cast<size_t>(f) * num_actions_ + action];
  return sum * inv_active_;
}

void LinearQFunction::Values(const Features& features, absl::Span<double> values) const {
  assert(static_cast<int>(values.size()) == num_actions_);
  for (double& v : values) v = 0.0;
  for (uint32_t f : features) {
    const double* w = &weights_[static_cast<size_t>(f) * num_actions_];
    for (int a = 0; a < num_actions_; ++a) values[a] += w[a];
  }
  for (double& v : values) v *= inv_active_;
}

double LinearQFunction::Update(const Features& features, int action, double target, double alpha) {
  const double delta = target - Value(features, action);
  const double step = alpha * delta;
  // All or nothing: a non-finite weight would poison every Q value that shares its tile, and
  // the checkpoint it lands in could not be restored. A weight is also kept within
  // max_weight_, so that the sum of a state's weights (its Q value) cannot overflow either.
  for (uint32_t f : features) {
    if (!(std::abs(weights_[static_cast<size_t>(f) * num_actions_ + action] + step) <=
          max_weight_)) {
      ++refused_updates_;
      return delta;
    }
  }
  for (uint32_t f : features) weights_[static_cast<size_t>(f) * num_actions_ + action] += step;
  return delta;
}

void LinearQFunction::SaveWeights(std::string* out) const {
  out->reserve(out->size() + SavedWeightsSize());
  CheckpointWriter writer(out);
  writer.PutBytes(kWeightsKind);
  writer.PutU64(projector_->num_features());
  writer.PutU32(static_cast<uint32_t>(num_actions_));
  writer.PutU32(static_cast<uint32_t>(projector_->num_active()));
  writer.PutDoubles(weights_);
}

size_t LinearQFunction::SavedWeightsSize() const {
  return 8 + kWeightsKind.size() + 8 + 4 + 4 + weights_.size() * sizeof(double);
}

absl::Status LinearQFunction::RestoreWeights(absl::string_view bytes) {
  CheckpointReader in(bytes);
  absl::string_view kind;
  if (absl::Status s = in.ReadBytes("LinearQFunction weights: kind", &kind); !s.ok()) return s;
  if (kind != kWeightsKind) {
    return absl::InvalidArgumentError(
        absl::StrCat("LinearQFunction::RestoreWeights: the bytes hold the weights of a '",
                     absl::CHexEscape(kind.substr(0, 64)), "', not of a LinearQFunction"));
  }
  uint64_t num_features;
  uint32_t num_actions, num_active;
  if (absl::Status s = in.ReadU64("LinearQFunction weights: num_features", &num_features);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = in.ReadU32("LinearQFunction weights: num_actions", &num_actions); !s.ok()) {
    return s;
  }
  if (absl::Status s = in.ReadU32("LinearQFunction weights: num_active", &num_active); !s.ok()) {
    return s;
  }
  if (num_features != projector_->num_features() ||
      num_actions != static_cast<uint32_t>(num_actions_) ||
      num_active != static_cast<uint32_t>(projector_->num_active())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "LinearQFunction::RestoreWeights: the weights were saved for num_features ", num_features,
        ", num_actions ", num_actions, ", num_active ", num_active, "; this function has ",
        projector_->num_features(), ", ", num_actions_, ", ", projector_->num_active()));
  }
  if (in.remaining() != weights_.size() * sizeof(double)) {
    return absl::DataLossError(absl::StrCat("LinearQFunction::RestoreWeights: ", in.remaining(),
                                            " bytes of weights, expected ",
                                            weights_.size() * sizeof(double)));
  }
  std::vector<double> weights(weights_.size());
  for (size_t i = 0; i < weights.size(); ++i) {
    if (absl::Status s = in.ReadDouble("LinearQFunction weights: weight", &weights[i]); !s.ok()) {
      return s;
    }
    if (!std::isfinite(weights[i])) {
      return absl::DataLossError(absl::StrCat("LinearQFunction::RestoreWeights: weight ", i,
                                              " is not finite (", weights[i], ")"));
    }
  }
  weights_.swap(weights);
  return absl::OkStatus();
}

}  // namespace dynamem
