// Appendix C's measurement: fuzzy Q-iteration on the two-link arm with the exact model and with
// the LLR model, and the discounted return J of their greedy policies over 100 start states
// (results in docs/results-learning.md; about 2 minutes in Release). Prints J for the exact model,
// the LLR model and uniformly random actions.
//
// The goal is not terminal (+10 in it, -1 elsewhere, as in Q-iteration over the whole state
// space), the grid is 20 x 20 x 15 x 15 (even along the angles so that 0 is a grid point), and the
// LLR model is built from 7.5e4 uniformly random transitions as in Appendix C but with K = 10: the
// linear fit over [s, u] has 7 parameters, and with the thesis' K = 5 every fit is degenerate.
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

#include "core/rl/exact_model.h"
#include "core/rl/learned_model.h"
#include "core/rl/q_iteration.h"
#include "core/sim/two_link_task.h"

namespace dynamem {
namespace {

int Run() {
  const TwoLinkDynamics dynamics = *TwoLinkDynamics::Create();
  TwoLinkTaskOptions task_options;
  task_options.goal_is_terminal = false;
  const TwoLinkTask task = *TwoLinkTask::Create(task_options);
  QIterationOptions options;
  options.points_per_dim = {20, 20, 15, 15};
  options.tolerance = 1e-3;
  auto evaluate = [&](const FuzzyQ& q) {
    return EvaluatePolicy(
               dynamics, task, [&](absl::Span<const double> x) { return q.Greedy(x); },
               EvaluationOptions())
        ->j;
  };
  std::mt19937_64 rng(11);
  std::uniform_int_distribution<int> action(0, task.num_actions() - 1);
  const double j_random = EvaluatePolicy(
                              dynamics, task, [&](absl::Span<const double>) { return action(rng); },
                              EvaluationOptions())
                              ->j;

  const ExactModel exact = *ExactModel::Create(dynamics, task);
  QIteration qi = *QIteration::Create(task, exact, options);
  const QIterationStats stats = qi.Run();
  const double j_exact = evaluate(qi.q());

  LearnedModelOptions llr;
  llr.k = 10;
  std::unique_ptr<LearnedModel> learned = *LearnedModel::Create(task, llr);
  std::vector<double> s(4), next(4);
  for (int i = 0; i < 75000; ++i) {
    SampleUniformState(task.state_space(), rng, absl::MakeSpan(s));
    const int a = action(rng);
    if (!dynamics.Step(s, task.action(a), absl::MakeSpan(next)).ok() ||
        !learned->Observe(s, a, task.Reward(s, a, next), next, false).ok()) {
      std::fprintf(stderr, "q_iteration_appendix_c: simulating transition %d failed\n", i);
      return 1;
    }
  }
  QIteration qi_llr = *QIteration::Create(task, *learned, options);
  const QIterationStats stats_llr = qi_llr.Run();
  const double j_llr = evaluate(qi_llr.q());
  std::printf(
      "two-link: exact J = %.2f (%d sweeps, converged %d); LLR J = %.2f (%d sweeps, %lld "
      "declined); random J = %.2f\n",
      j_exact, stats.sweeps, stats.converged ? 1 : 0, j_llr, stats_llr.sweeps,
      static_cast<long long>(stats_llr.rejected), j_random);
  return stats.converged && std::isfinite(j_llr) ? 0 : 1;
}

}  // namespace
}  // namespace dynamem

int main() { return dynamem::Run(); }
