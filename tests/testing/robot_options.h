// The session options of a robot that knows its task and nothing of the method: a BoxTask's
// state space, actions, goal boxes and safe box, the algorithm and the seed, every other field
// unset so that the daemon chooses. Shared by the tests that compare the daemon's defaults with
// core's (tests/proto/) and drive the classic-control systems through dynamemd (tests/client/).
// A pure function.
#ifndef DYNAMEM_TESTS_TESTING_ROBOT_OPTIONS_H_
#define DYNAMEM_TESTS_TESTING_ROBOT_OPTIONS_H_

#include <cstdint>

#include "core/rl/box_task.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem::testing {

inline v1::SessionOptions RobotOptions(const BoxTask& task, v1::Algorithm algorithm,
                                       uint64_t seed) {
  v1::SessionOptions options;
  const StateSpace& space = task.state_space();
  for (int d = 0; d < space.dim(); ++d) {
    v1::StateDimension* dim = options.add_state();
    dim->set_lower(space.lower[d]);
    dim->set_upper(space.upper[d]);
  }
  for (int a = 0; a < task.num_actions(); ++a) {
    const absl::Span<const double> u = task.action(a);
    options.add_actions()->mutable_values()->Add(u.begin(), u.end());
  }
  const auto write = [](const StateBox& box, v1::Box* out) {
    out->mutable_lower()->Add(box.lower.begin(), box.lower.end());
    out->mutable_upper()->Add(box.upper.begin(), box.upper.end());
  };
  for (const StateBox& goal : task.options().goals) write(goal, options.add_goals());
  if (!task.options().safe.lower.empty()) write(task.options().safe, options.mutable_safe());
  options.mutable_agent()->set_algorithm(algorithm);
  options.mutable_agent()->set_seed(seed);
  return options;
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_ROBOT_OPTIONS_H_
