#include "core/rl/planning_budget.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::Status PlanningBudgetOptions::Validate() const {
  if (max_transitions < -1) {
    return absl::InvalidArgumentError(
        absl::StrCat("PlanningBudgetOptions.max_transitions must be >= 0 or -1 (no limit), got ",
                     max_transitions));
  }
  if (!(max_seconds > 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("PlanningBudgetOptions.max_seconds must be > 0, got ", max_seconds));
  }
  if (max_transitions == -1 && std::isinf(max_seconds)) {
    return absl::InvalidArgumentError(
        "PlanningBudgetOptions.max_seconds must be finite when max_transitions is -1 (no count "
        "limit), or planning never ends");
  }
  return absl::OkStatus();
}

PlanningBudget::PlanningBudget(const PlanningBudgetOptions& options,
                               const std::function<bool()>* proceed)
    : max_transitions_(options.max_transitions),
      proceed_(proceed),
      timed_(std::isfinite(options.max_seconds)) {
  if (!timed_) return;
  if (options.max_seconds > kNoTimeLimitAbove) {
    // duration_cast of such a limit overflows the clock's int64 ticks (undefined behaviour,
    // in practice a deadline in the past that stopped planning at once).
    deadline_ = Clock::time_point::max();
  } else {
    deadline_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                   std::chrono::duration<double>(options.max_seconds));
  }
}

bool PlanningBudget::Next() {
  if (max_transitions_ >= 0 && used_ >= max_transitions_) return false;
  if (proceed_ != nullptr && !(*proceed_)()) return false;
  if (timed_ && Clock::now() >= deadline_) return false;
  ++used_;
  return true;
}

}  // namespace dynamem
