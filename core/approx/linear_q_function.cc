#include "core/approx/linear_q_function.h"

#include <cassert>
#include <cmath>
#include <random>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dynamem {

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
  return std::unique_ptr<LinearQFunction>(new LinearQFunction(std::move(projector), options));
}

LinearQFunction::LinearQFunction(std::unique_ptr<Projector> projector,
                                 const LinearQOptions& options)
    : projector_(std::move(projector)),
      num_actions_(options.num_actions),
      inv_active_(1.0 / projector_->num_active()),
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
  for (uint32_t f : features) weights_[static_cast<size_t>(f) * num_actions_ + action] += step;
  return delta;
}

}  // namespace dynamem
