#include "core/rl/task.h"

#include <cassert>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::Status StateSpace::Validate() const {
  if (lower.empty() || lower.size() != upper.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("StateSpace.lower and .upper must have the same length >= 1, got ",
                     lower.size(), " and ", upper.size()));
  }
  if (!periodic.empty() && periodic.size() != lower.size()) {
    return absl::InvalidArgumentError(absl::StrCat("StateSpace.periodic must be empty or have ",
                                                   lower.size(), " entries, got ",
                                                   periodic.size()));
  }
  for (size_t d = 0; d < lower.size(); ++d) {
    if (!std::isfinite(lower[d]) || !std::isfinite(upper[d]) || !(lower[d] < upper[d])) {
      return absl::InvalidArgumentError(absl::StrCat("StateSpace.lower[", d, "] < upper[", d,
                                                     "] must hold with both finite, got ", lower[d],
                                                     " and ", upper[d]));
    }
  }
  return absl::OkStatus();
}

double StateSpace::Wrap(int d, double x) const {
  if (!is_periodic(d) || (x >= lower[d] && x < upper[d])) return x;
  const double period = upper[d] - lower[d];
  const double wrapped = x - period * std::floor((x - lower[d]) / period);
  return wrapped < upper[d] ? wrapped : lower[d];
}

void SampleUniformState(const StateSpace& space, std::mt19937_64& rng, absl::Span<double> state) {
  assert(static_cast<int>(state.size()) == space.dim());
  for (int d = 0; d < space.dim(); ++d) {
    state[d] = std::uniform_real_distribution<double>(space.lower[d], space.upper[d])(rng);
  }
}

Task::Task(StateSpace state_space, const std::vector<std::vector<double>>& actions, int max_steps)
    : state_space_(std::move(state_space)),
      action_dim_(actions.empty() ? 1 : static_cast<int>(actions.front().size())),
      max_steps_(max_steps) {
  for (const std::vector<double>& a : actions) {
    assert(static_cast<int>(a.size()) == action_dim_);
    actions_.insert(actions_.end(), a.begin(), a.end());
  }
}

absl::Span<const double> Task::action(int index) const {
  assert(index >= 0 && index < num_actions());
  return absl::MakeConstSpan(actions_).subspan(static_cast<size_t>(index) * action_dim_,
                                               action_dim_);
}

}  // namespace dynamem
