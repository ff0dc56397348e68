// ExactModel: the Model of an agent that knows the true system (thesis Fig. 4-8, "Dyna with the
// exact model", prediction interval I = [0, 0]): every answer is accepted; the next state comes
// from the Dynamics, the reward and the goal from the Task, and lead-ins from the dynamics run
// backwards one sampling interval. A lead-in is declined when the forward step from it misses
// its target by more than kLeadInTolerance of the state space's extent in some dimension: no
// state leads there under that action (the forward dynamics clip, e.g. the pendulum's omega at
// +-10 pi, so running backwards from a target beyond what a clipped step reaches invents a
// predecessor). Borrows both (they must outlive it); immutable and thread-safe.
#ifndef DYNAMEM_CORE_RL_EXACT_MODEL_H_
#define DYNAMEM_CORE_RL_EXACT_MODEL_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/dynamics.h"
#include "core/rl/model.h"
#include "core/rl/task.h"

namespace dynamem {

class ExactModel final : public Model {
 public:
  // INVALID_ARGUMENT when the dimensions of `dynamics` and `task` differ.
  static absl::StatusOr<ExactModel> Create(const Dynamics& dynamics, const Task& task);

  // Checks the arguments; nothing to learn.
  absl::Status Observe(absl::Span<const double> state, int action, double reward,
                       absl::Span<const double> next_state, Termination termination) override;
  absl::StatusOr<ModelAnswer> Predict(absl::Span<const double> state, int action,
                                      absl::Span<double> next_state) const override;
  // UNIMPLEMENTED when the dynamics has no StepBackward.
  absl::Status LeadIns(absl::Span<const double> target,
                       std::vector<ModelLeadIn>* lead_ins) const override;

  // Far above the backward step's own integration error (at most 1e-2 of omega's 20 pi on the
  // pendulum), far below a tile (1/30 of the extent).
  static constexpr double kLeadInTolerance = 1e-3;

 private:
  ExactModel(const Dynamics& dynamics, const Task& task) : dynamics_(&dynamics), task_(&task) {}
  absl::Status CheckAction(int action) const;
  // Whether `reached` is `target` within kLeadInTolerance (periodic dimensions the short way).
  bool Reaches(absl::Span<const double> reached, absl::Span<const double> target) const;

  const Dynamics* dynamics_;  // borrowed
  const Task* task_;          // borrowed
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_EXACT_MODEL_H_
