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

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_CLASSIC_CONTROL_H_
