// Fuzzy Q-iteration (thesis Algorithm 1 and Appendix C, after Busoniu et al., the thesis' [20]):
// Q(x, a) = sum_i phi_i(x) theta[i, a] over the multilinear membership functions phi of a regular
// grid, iterated synchronously on the transitions a Model predicts from every grid point, and
// Appendix C's measure J, the mean discounted return of a policy over evenly spread start states.
// QIteration borrows the task and the model only inside Create (the transitions are cached);
// FuzzyGrid and FuzzyQ are values. Const methods are thread-safe; Sweep and Run mutate.
#ifndef DYNAMEM_CORE_RL_Q_ITERATION_H_
#define DYNAMEM_CORE_RL_Q_ITERATION_H_

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/dynamics.h"
#include "core/rl/model.h"
#include "core/rl/task.h"

namespace dynamem {

// A regular grid over a StateSpace with its multilinear ("fuzzy", triangular) interpolation. A
// closed dimension of n points spans [lower, upper] with step (upper - lower) / (n - 1) and a
// state outside it is clamped to the nearest face; a periodic dimension of n points spans
// [lower, upper) with step (upper - lower) / n, so its last and first points are neighbours
// across the seam. Point indices are mixed-radix with dimension 0 fastest.
class FuzzyGrid {
 public:
  // INVALID_ARGUMENT unless `space` is valid, points_per_dim has one entry >= 2 per dimension, the
  // dimension is at most kMaxDim and the grid has at most 2^31 - 1 points.
  static absl::StatusOr<FuzzyGrid> Create(const StateSpace& space,
                                          const std::vector<int>& points_per_dim);
  static constexpr int kMaxDim = 16;

  int dim() const { return static_cast<int>(points_.size()); }
  int num_points() const { return num_points_; }
  // The 2^dim grid points whose membership can be non-zero at a state.
  int num_corners() const { return 1 << dim(); }
  const std::vector<int>& points_per_dim() const { return points_; }

  // The coordinates of point `index` in [0, num_points()) (asserted) into `x` (dim entries).
  void Point(int index, absl::Span<double> x) const;
  // The num_corners() points around `x` and their memberships phi_i(x), >= 0 and summing to 1,
  // into `indices` and `weights` (num_corners() entries each, asserted). x must be finite.
  void Weights(absl::Span<const double> x, absl::Span<int> indices,
               absl::Span<double> weights) const;

 private:
  FuzzyGrid(const StateSpace& space, const std::vector<int>& points_per_dim);

  StateSpace space_;
  std::vector<int> points_;
  std::vector<int> strides_;
  std::vector<double> steps_;
  int num_points_ = 1;
};

// Q(x, a) = sum_i phi_i(x) theta[i, a]: one parameter per grid point and discrete action.
class FuzzyQ {
 public:
  // All parameters `initial_value`.
  FuzzyQ(FuzzyGrid grid, int num_actions, double initial_value);

  const FuzzyGrid& grid() const { return grid_; }
  int num_actions() const { return num_actions_; }
  // theta[point, action], point-major.
  double theta(int point, int action) const {
    return theta_[static_cast<size_t>(point) * num_actions_ + action];
  }
  absl::Span<const double> parameters() const { return theta_; }
  absl::Span<double> mutable_parameters() { return absl::MakeSpan(theta_); }

  // Q(x, a) for every action into `values` (num_actions entries, asserted).
  void Values(absl::Span<const double> x, absl::Span<double> values) const;
  // The greedy action at x, ties to the smallest index (GreedyAction).
  int Greedy(absl::Span<const double> x) const;

 private:
  FuzzyGrid grid_;
  int num_actions_;
  std::vector<double> theta_;
};

struct QIterationOptions {
  // Grid points per state dimension; required, one entry >= 2 per dimension of the task.
  std::vector<int> points_per_dim;
  // Discount factor. Default 0.98, the thesis' Chapter 4 value; Appendix C does not state its
  // own (see docs/results-learning.md). In [0, 1).
  double gamma = 0.98;
  // Iteration stops when no parameter changed by more than this in a sweep, so the result is
  // within gamma * tolerance / (1 - gamma) of the fixed point. Default 1e-6. > 0.
  double tolerance = 1e-6;
  // Sweep limit. Default 5000 (gamma^5000 < 1e-43 at 0.98). >= 1.
  int max_sweeps = 5000;
  // theta_0. Default 0. Finite. Also the value a pair keeps when the model declined it.
  double initial_value = 0.0;

  // Checks every field for a task of `state_dim` dimensions; the message names the field and
  // the allowed range.
  absl::Status Validate(int state_dim) const;
};

struct QIterationStats {
  int sweeps = 0;
  // The largest parameter change of the last sweep.
  double last_change = 0.0;
  bool converged = false;
  // Grid-point/action pairs whose model answer was not accepted: they are never updated and keep
  // initial_value (Q-iteration has no other source for them; the count says how far to trust
  // the result).
  int64_t rejected = 0;
  // Pairs whose predicted next state the task calls terminal: target r, no bootstrap.
  int64_t terminal_transitions = 0;
  // Grid points the task calls terminal: their parameters stay 0, the value of a state where
  // the trial has ended, and the model is not asked about them.
  int64_t terminal_points = 0;
};

class QIteration {
 public:
  // Builds the grid over task.state_space() and asks `model` once for every non-terminal grid
  // point and action, caching each next state's corners and weights so that a sweep is a
  // gather. INVALID_ARGUMENT for invalid options or a model/task mismatch; a model error is
  // returned as is. `task` and `model` are not kept.
  static absl::StatusOr<QIteration> Create(const Task& task, const Model& model,
                                           const QIterationOptions& options);

  // One synchronous sweep theta_{k+1}[i, a] = r + gamma * max_b Q_k(x'_{i,a}, b); returns the
  // largest change.
  double Sweep();
  // Sweeps until the largest change is below the tolerance or max_sweeps sweeps were made in
  // this call.
  QIterationStats Run();

  const FuzzyQ& q() const { return q_; }
  const QIterationStats& stats() const { return stats_; }

 private:
  // kKeep: a declined pair or a terminal grid point, whose parameter does not change.
  enum class Kind : uint8_t { kBootstrap, kTerminal, kKeep };

  QIteration(const QIterationOptions& options, FuzzyQ q) : options_(options), q_(std::move(q)) {}

  QIterationOptions options_;
  FuzzyQ q_;
  QIterationStats stats_;
  // Per pair p = point * num_actions + action: its kind, reward, and the corners and weights of
  // its next state (num_corners entries from p * num_corners).
  std::vector<Kind> kind_;
  std::vector<double> reward_;
  std::vector<int> corners_;
  std::vector<double> weights_;
  std::vector<double> next_;    // theta_{k+1}, swapped with the FuzzyQ's parameters
  std::vector<double> values_;  // scratch, num_actions
};

// A policy: the discrete action to take in a state.
using PolicyRef = absl::FunctionRef<int(absl::Span<const double>)>;

// Appendix C's J: "a set of 100 initial states is generated evenly over the state-space".
struct EvaluationOptions {
  // The dimensions the start states are spread over, on a points_per_dim^|dims| grid of cell
  // centres lower + (j + 1/2) (upper - lower) / points_per_dim; every other dimension starts at
  // the middle of its bounds (0 for the angles and velocities of the pendulum and the two-link
  // arm, so {0, 1} there is Fig. C-1's slice omega = 0). Default {0, 1} with 10 points: 100
  // states. Distinct indices in [0, state_dim).
  std::vector<int> dims = {0, 1};
  // Default 10. >= 1.
  int points_per_dim = 10;
  // Discount of the return. Default 0.98. In [0, 1].
  double gamma = 0.98;
  // Steps simulated from each start unless the task calls a state terminal first; 0 (default)
  // means the task's max_steps.
  int horizon = 0;

  // Checks every field for a task of `state_dim` dimensions.
  absl::Status Validate(int state_dim) const;
};

// The start states of `options`, in mixed-radix order with dims[0] fastest.
absl::StatusOr<std::vector<std::vector<double>>> EvenStartStates(const StateSpace& space,
                                                                 const EvaluationOptions& options);

struct Evaluation {
  // Mean over the start states of sum_k gamma^k r_{k+1}.
  double j = 0.0;
  // Start states whose trajectory reached a terminal state, and the mean steps simulated.
  int reached_terminal = 0;
  int num_starts = 0;
  double mean_steps = 0.0;
};

// Simulates `policy` with the exact `dynamics` and the task's reward from every start state of
// `options` (a start state the task calls terminal contributes return 0).
absl::StatusOr<Evaluation> EvaluatePolicy(const Dynamics& dynamics, const Task& task,
                                          PolicyRef policy, const EvaluationOptions& options);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_Q_ITERATION_H_
