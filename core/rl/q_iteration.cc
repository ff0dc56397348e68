#include "core/rl/q_iteration.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>

#include "absl/container/inlined_vector.h"
#include "absl/strings/str_cat.h"
#include "core/rl/epsilon_greedy.h"
#include "core/util/validate.h"

namespace dynamem {

absl::StatusOr<FuzzyGrid> FuzzyGrid::Create(const StateSpace& space,
                                            const std::vector<int>& points_per_dim) {
  if (absl::Status s = space.Validate(); !s.ok()) return s;
  if (static_cast<int>(points_per_dim.size()) != space.dim()) {
    return absl::InvalidArgumentError(
        absl::StrCat("FuzzyGrid: points_per_dim has ", points_per_dim.size(),
                     " entries, expected the state dim ", space.dim()));
  }
  if (space.dim() > kMaxDim) {
    return absl::InvalidArgumentError(
        absl::StrCat("FuzzyGrid: the state dim must be at most ", kMaxDim, ", got ", space.dim()));
  }
  int64_t total = 1;
  for (size_t d = 0; d < points_per_dim.size(); ++d) {
    if (points_per_dim[d] < 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("FuzzyGrid: points_per_dim[", d, "] must be >= 2, got ", points_per_dim[d]));
    }
    total *= points_per_dim[d];
    if (total > std::numeric_limits<int>::max()) {
      return absl::InvalidArgumentError(
          "FuzzyGrid: points_per_dim: the grid must have at most 2^31 - 1 points");
    }
  }
  return FuzzyGrid(space, points_per_dim);
}

FuzzyGrid::FuzzyGrid(const StateSpace& space, const std::vector<int>& points_per_dim)
    : space_(space), points_(points_per_dim) {
  for (int d = 0; d < dim(); ++d) {
    strides_.push_back(num_points_);
    num_points_ *= points_[d];
    const double range = space_.upper[d] - space_.lower[d];
    steps_.push_back(range / (space_.is_periodic(d) ? points_[d] : points_[d] - 1));
  }
}

void FuzzyGrid::Point(int index, absl::Span<double> x) const {
  assert(index >= 0 && index < num_points_);
  assert(static_cast<int>(x.size()) == dim());
  for (int d = 0; d < dim(); ++d) {
    const int j = (index / strides_[d]) % points_[d];
    // The last point of a closed dimension is its upper bound exactly, not up to rounding.
    x[d] = (!space_.is_periodic(d) && j == points_[d] - 1) ? space_.upper[d]
                                                           : space_.lower[d] + j * steps_[d];
  }
}

void FuzzyGrid::Weights(absl::Span<const double> x, absl::Span<int> indices,
                        absl::Span<double> weights) const {
  assert(static_cast<int>(x.size()) == dim());
  assert(static_cast<int>(indices.size()) == num_corners());
  assert(static_cast<int>(weights.size()) == num_corners());
  // Per dimension: the lower neighbour's index offset, the upper's, and the upper's membership.
  int low[kMaxDim], high[kMaxDim];
  double frac[kMaxDim];
  for (int d = 0; d < dim(); ++d) {
    assert(std::isfinite(x[d]));
    const int n = points_[d];
    double t;
    if (space_.is_periodic(d)) {
      const double period = space_.upper[d] - space_.lower[d];
      double u = std::fmod(x[d] - space_.lower[d], period);
      if (u < 0.0) u += period;
      t = u / steps_[d];
    } else {
      t = (std::clamp(x[d], space_.lower[d], space_.upper[d]) - space_.lower[d]) / steps_[d];
    }
    // A closed dimension's last cell also holds its upper face; rounding can put a periodic t at n.
    const int last_cell = space_.is_periodic(d) ? n - 1 : n - 2;
    const int j = std::clamp(static_cast<int>(std::floor(t)), 0, last_cell);
    frac[d] = std::clamp(t - j, 0.0, 1.0);
    low[d] = j * strides_[d];
    high[d] = ((j + 1) % n) * strides_[d];
  }
  for (int c = 0; c < num_corners(); ++c) {
    int index = 0;
    double weight = 1.0;
    for (int d = 0; d < dim(); ++d) {
      if (c & (1 << d)) {
        index += high[d];
        weight *= frac[d];
      } else {
        index += low[d];
        weight *= 1.0 - frac[d];
      }
    }
    indices[c] = index;
    weights[c] = weight;
  }
}

FuzzyQ::FuzzyQ(FuzzyGrid grid, int num_actions, double initial_value)
    : grid_(std::move(grid)),
      num_actions_(num_actions),
      theta_(static_cast<size_t>(grid_.num_points()) * num_actions, initial_value) {}

void FuzzyQ::Values(absl::Span<const double> x, absl::Span<double> values) const {
  assert(static_cast<int>(values.size()) == num_actions_);
  absl::InlinedVector<int, 16> indices(grid_.num_corners());
  absl::InlinedVector<double, 16> weights(grid_.num_corners());
  grid_.Weights(x, absl::MakeSpan(indices), absl::MakeSpan(weights));
  std::fill(values.begin(), values.end(), 0.0);
  for (int c = 0; c < grid_.num_corners(); ++c) {
    const double* row = &theta_[static_cast<size_t>(indices[c]) * num_actions_];
    for (int a = 0; a < num_actions_; ++a) values[a] += weights[c] * row[a];
  }
}

int FuzzyQ::Greedy(absl::Span<const double> x) const {
  absl::InlinedVector<double, 16> values(num_actions_);
  Values(x, absl::MakeSpan(values));
  return GreedyAction(values);
}

absl::Status QIterationOptions::Validate(int state_dim) const {
  if (static_cast<int>(points_per_dim.size()) != state_dim) {
    return absl::InvalidArgumentError(
        absl::StrCat("QIterationOptions.points_per_dim: has ", points_per_dim.size(),
                     " entries, expected the task's state_dim ", state_dim));
  }
  for (size_t d = 0; d < points_per_dim.size(); ++d) {
    if (points_per_dim[d] < 2) {
      return absl::InvalidArgumentError(absl::StrCat("QIterationOptions.points_per_dim[", d,
                                                     "] must be >= 2, got ", points_per_dim[d]));
    }
  }
  if (!(gamma >= 0.0 && gamma < 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("QIterationOptions.gamma must be in [0, 1), got ", gamma));
  }
  if (absl::Status s = CheckPositive("QIterationOptions.tolerance", tolerance); !s.ok()) return s;
  if (max_sweeps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("QIterationOptions.max_sweeps must be >= 1, got ", max_sweeps));
  }
  if (!std::isfinite(initial_value)) {
    return absl::InvalidArgumentError(
        absl::StrCat("QIterationOptions.initial_value must be finite, got ", initial_value));
  }
  return absl::OkStatus();
}

absl::StatusOr<QIteration> QIteration::Create(const Task& task, const Model& model,
                                              const QIterationOptions& options) {
  if (absl::Status s = options.Validate(task.state_dim()); !s.ok()) return s;
  absl::StatusOr<FuzzyGrid> grid = FuzzyGrid::Create(task.state_space(), options.points_per_dim);
  if (!grid.ok()) return grid.status();
  const int num_actions = task.num_actions();
  const int64_t pairs = static_cast<int64_t>(grid->num_points()) * num_actions;
  if (pairs > std::numeric_limits<int>::max()) {
    return absl::InvalidArgumentError(
        "QIterationOptions.points_per_dim: grid points times actions must be at most 2^31 - 1");
  }
  QIteration qi(options, FuzzyQ(*std::move(grid), num_actions, options.initial_value));
  const FuzzyGrid& g = qi.q_.grid();
  const int corners = g.num_corners();
  qi.kind_.assign(pairs, Kind::kKeep);
  qi.reward_.assign(pairs, 0.0);
  qi.corners_.assign(static_cast<size_t>(pairs) * corners, 0);
  qi.weights_.assign(static_cast<size_t>(pairs) * corners, 0.0);
  qi.values_.resize(num_actions);
  absl::Span<double> theta = qi.q_.mutable_parameters();
  std::vector<double> x(task.state_dim()), next(task.state_dim());
  for (int i = 0; i < g.num_points(); ++i) {
    g.Point(i, absl::MakeSpan(x));
    if (task.IsTerminal(x)) {
      std::fill(theta.begin() + static_cast<size_t>(i) * num_actions,
                theta.begin() + static_cast<size_t>(i + 1) * num_actions, 0.0);
      ++qi.stats_.terminal_points;
      continue;
    }
    for (int a = 0; a < num_actions; ++a) {
      const size_t p = static_cast<size_t>(i) * num_actions + a;
      absl::StatusOr<ModelAnswer> answer = model.Predict(x, a, absl::MakeSpan(next));
      if (!answer.ok()) return answer.status();
      if (!answer->accepted) {
        ++qi.stats_.rejected;
        continue;
      }
      if (!std::isfinite(answer->reward) ||
          !CheckFiniteVector(next, task.state_dim(), "next state").ok()) {
        return absl::InternalError(absl::StrCat("QIteration: the model's accepted answer at grid ",
                                                "point ", i, ", action ", a, " is not finite"));
      }
      qi.reward_[p] = answer->reward;
      if (answer->terminal) {
        qi.kind_[p] = Kind::kTerminal;
        ++qi.stats_.terminal_transitions;
        continue;
      }
      qi.kind_[p] = Kind::kBootstrap;
      g.Weights(next, absl::MakeSpan(&qi.corners_[p * corners], corners),
                absl::MakeSpan(&qi.weights_[p * corners], corners));
    }
  }
  qi.next_.assign(theta.begin(), theta.end());
  return qi;
}

double QIteration::Sweep() {
  const int num_actions = q_.num_actions();
  const int corners = q_.grid().num_corners();
  const absl::Span<const double> theta = q_.parameters();
  double max_change = 0.0;
  for (size_t p = 0; p < kind_.size(); ++p) {
    if (kind_[p] == Kind::kKeep) continue;
    double target = reward_[p];
    if (kind_[p] == Kind::kBootstrap) {
      std::fill(values_.begin(), values_.end(), 0.0);
      const int* index = &corners_[p * corners];
      const double* weight = &weights_[p * corners];
      for (int c = 0; c < corners; ++c) {
        const double* row = &theta[static_cast<size_t>(index[c]) * num_actions];
        for (int b = 0; b < num_actions; ++b) values_[b] += weight[c] * row[b];
      }
      target += options_.gamma * *std::max_element(values_.begin(), values_.end());
    }
    max_change = std::max(max_change, std::fabs(target - theta[p]));
    next_[p] = target;
  }
  std::copy(next_.begin(), next_.end(), q_.mutable_parameters().begin());
  ++stats_.sweeps;
  stats_.last_change = max_change;
  stats_.converged = max_change < options_.tolerance;
  return max_change;
}

QIterationStats QIteration::Run() {
  for (int k = 0; k < options_.max_sweeps; ++k) {
    if (Sweep() < options_.tolerance) break;
  }
  return stats_;
}

absl::Status EvaluationOptions::Validate(int state_dim) const {
  if (dims.empty()) return absl::InvalidArgumentError("EvaluationOptions.dims must not be empty");
  for (size_t i = 0; i < dims.size(); ++i) {
    if (dims[i] < 0 || dims[i] >= state_dim) {
      return absl::InvalidArgumentError(absl::StrCat(
          "EvaluationOptions.dims[", i, "] must be in [0, ", state_dim, "), got ", dims[i]));
    }
    if (std::count(dims.begin(), dims.end(), dims[i]) > 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("EvaluationOptions.dims: dimension ", dims[i], " is listed twice"));
    }
  }
  if (points_per_dim < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("EvaluationOptions.points_per_dim must be >= 1, got ", points_per_dim));
  }
  if (std::pow(static_cast<double>(points_per_dim), dims.size()) > 1e7) {
    return absl::InvalidArgumentError(
        "EvaluationOptions.points_per_dim: points_per_dim^|dims| must be at most 1e7 starts");
  }
  if (!(gamma >= 0.0 && gamma <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("EvaluationOptions.gamma must be in [0, 1], got ", gamma));
  }
  if (horizon < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("EvaluationOptions.horizon must be >= 0, got ", horizon));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::vector<double>>> EvenStartStates(const StateSpace& space,
                                                                 const EvaluationOptions& options) {
  if (absl::Status s = space.Validate(); !s.ok()) return s;
  if (absl::Status s = options.Validate(space.dim()); !s.ok()) return s;
  std::vector<double> middle(space.dim());
  for (int d = 0; d < space.dim(); ++d) middle[d] = 0.5 * (space.lower[d] + space.upper[d]);
  int count = 1;
  for (size_t i = 0; i < options.dims.size(); ++i) count *= options.points_per_dim;
  std::vector<std::vector<double>> starts(count, middle);
  for (int s = 0; s < count; ++s) {
    int rest = s;
    for (int d : options.dims) {
      const int j = rest % options.points_per_dim;
      rest /= options.points_per_dim;
      starts[s][d] =
          space.lower[d] + (j + 0.5) * (space.upper[d] - space.lower[d]) / options.points_per_dim;
    }
  }
  return starts;
}

absl::StatusOr<Evaluation> EvaluatePolicy(const Dynamics& dynamics, const Task& task,
                                          PolicyRef policy, const EvaluationOptions& options) {
  if (dynamics.state_dim() != task.state_dim() || dynamics.action_dim() != task.action_dim()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "EvaluatePolicy: dynamics has state_dim ", dynamics.state_dim(), " and action_dim ",
        dynamics.action_dim(), ", task has ", task.state_dim(), " and ", task.action_dim()));
  }
  absl::StatusOr<std::vector<std::vector<double>>> starts =
      EvenStartStates(task.state_space(), options);
  if (!starts.ok()) return starts.status();
  const int horizon = options.horizon > 0 ? options.horizon : task.max_steps();
  Evaluation result;
  result.num_starts = static_cast<int>(starts->size());
  int64_t steps = 0;
  std::vector<double> next(task.state_dim());
  for (std::vector<double>& x : *starts) {
    double ret = 0.0, discount = 1.0;
    bool terminal = task.IsTerminal(x);
    for (int k = 0; k < horizon && !terminal; ++k) {
      const int a = policy(x);
      if (a < 0 || a >= task.num_actions()) {
        return absl::InvalidArgumentError(
            absl::StrCat("EvaluatePolicy: the policy's action must be in [0, ", task.num_actions(),
                         "), got ", a));
      }
      if (absl::Status s = dynamics.Step(x, task.action(a), absl::MakeSpan(next)); !s.ok()) {
        return s;
      }
      ret += discount * task.Reward(x, a, next);
      discount *= options.gamma;
      x.swap(next);
      ++steps;
      terminal = task.IsTerminal(x);
    }
    result.j += ret;
    result.reached_terminal += terminal;
  }
  result.j /= result.num_starts;
  result.mean_steps = static_cast<double>(steps) / result.num_starts;
  return result;
}

}  // namespace dynamem
