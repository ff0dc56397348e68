// PlanningBudget: how many model transitions a planning agent may make in one real time step,
// given as a count (the thesis' N_m = 3) or as wall time (Section 2-3-3: plan "as long as there
// is time left" in the sampling interval), or both, whichever runs out first. A budget is a
// small value created per step; not thread-safe.
#ifndef DYNAMEM_CORE_RL_PLANNING_BUDGET_H_
#define DYNAMEM_CORE_RL_PLANNING_BUDGET_H_

#include <chrono>
#include <functional>
#include <limits>

#include "absl/status/status.h"

namespace dynamem {

struct PlanningBudgetOptions {
  // Model transitions per real step, accepted or discarded (a discarded answer is not replaced,
  // Section 4-3-1). Default 3 (thesis' N_m). >= 0, or -1 for no count limit.
  int max_transitions = 3;
  // Wall time per real step, s. Default infinity (no time limit). > 0. With max_transitions = -1
  // it must be finite. A limit above PlanningBudget::kNoTimeLimitAbove is no time limit in practice
  // (and too long for the clock's nanoseconds): the deadline saturates at the clock's end.
  double max_seconds = std::numeric_limits<double>::infinity();

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class PlanningBudget {
 public:
  // About 31.7 years: a deadline this far off is still representable (steady_clock counts int64
  // nanoseconds, ~292 years), so longer limits need not be converted at all.
  static constexpr double kNoTimeLimitAbove = 1e9;

  // Starts the clock now. `proceed`, when given, is asked before every model transition: false
  // ends the budget there (a host stopping its planning, for a shutdown), and the call may wait
  // while the host lets other work in between two transitions (the time it waits is spent from
  // a time limit). Borrowed: it must outlive the budget.
  explicit PlanningBudget(const PlanningBudgetOptions& options,
                          const std::function<bool()>* proceed = nullptr);

  // True when one more model transition fits, and counts it as used.
  bool Next();
  // Model transitions granted so far.
  int used() const { return used_; }

 private:
  using Clock = std::chrono::steady_clock;

  int max_transitions_;
  const std::function<bool()>* proceed_;
  bool timed_;
  Clock::time_point deadline_;
  int used_ = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_PLANNING_BUDGET_H_
