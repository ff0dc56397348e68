// The classic-control systems as the learning tests see them (the cart-pole, the mountain car):
// a system's dynamics and task, the range of returns its Q values must stay within, how many
// real episodes a run may take and the criterion a trial must meet; and the switch to the long
// runs. In process (tests/core/rl/) and through dynamemd (tests/client/) alike. Borrows the
// dynamics and the task; plain values, not thread-safe.
#ifndef DYNAMEM_TESTS_TESTING_CLASSIC_CONTROL_H_
#define DYNAMEM_TESTS_TESTING_CLASSIC_CONTROL_H_

#include <cstdlib>
#include <functional>
#include <string>

#include "core/rl/box_task.h"
#include "core/rl/dynamics.h"

namespace dynamem::testing {

// DYNAMEM_LEARNING_LONG=1: the learning tests run 10 seeds instead of their short default.
inline bool LearningLong() {
  const char* value = std::getenv("DYNAMEM_LEARNING_LONG");
  return value != nullptr && std::string(value) == "1";
}

struct ClassicControlSystem {
  std::string name;
  const Dynamics* dynamics;
  const BoxTask* task;
  // The least and the largest possible return under `gamma`.
  double lowest_return;
  double highest_return;
  int max_episodes;
  // Whether a trial (its steps, whether it ended in the goal) meets the learning criterion.
  std::function<bool(int steps, bool goal)> criterion;
};

// The cart-pole over `dynamics` and `task` (MakeCartPoleTask): a trial meets the criterion when
// it balances for the task's every step; a reward of -1 at the failure, else 0.
inline ClassicControlSystem CartPoleSystem(const Dynamics& dynamics, const BoxTask& task) {
  const int max_steps = task.max_steps();
  return {"cart-pole (balance 500 steps)",
          &dynamics,
          &task,
          -1.0,
          0.0,
          1000,
          [max_steps](int steps, bool) { return steps == max_steps; }};
}

// The mountain car over `dynamics` and `task` (MakeMountainCarTask): a trial meets the
// criterion when it reaches the goal within 200 steps; a reward of -1 per step (gamma 0.98).
inline ClassicControlSystem MountainCarSystem(const Dynamics& dynamics, const BoxTask& task) {
  return {"mountain car (goal within 200 steps)",
          &dynamics,
          &task,
          -1.0 / (1 - 0.98),
          0.0,
          500,
          [](int steps, bool goal) { return goal && steps <= 200; }};
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_CLASSIC_CONTROL_H_
