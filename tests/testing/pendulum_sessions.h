// The pendulum swing-up as the service tests and benchmarks use it: its SessionOptions (those of
// `dynamem train --env pendulum`: the lab's agent with the thesis' tile interval limit, through
// proto/convert/options.h) for any algorithm including ALGORITHM_NONE, and transitions of the
// real simulator from uniformly random states under random actions, seeded. Pure functions.
#ifndef DYNAMEM_TESTS_TESTING_PENDULUM_SESSIONS_H_
#define DYNAMEM_TESTS_TESTING_PENDULUM_SESSIONS_H_

#include <cstdint>
#include <cstdlib>
#include <random>
#include <vector>

#include "absl/types/span.h"
#include "core/rl/agent_factory.h"
#include "core/rl/remote_task.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.pb.h"
#include "proto/convert/options.h"

namespace dynamem::testing {

inline v1::SessionOptions PendulumSession(v1::Algorithm algorithm, uint64_t seed = 7) {
  AgentConfig agent;
  agent.limit = IntervalLimit::kTile;
  agent.q.seed = seed;
  agent.td.seed = seed + 2;
  agent.td.planning.max_transitions = 3;
  switch (algorithm) {
    case v1::ALGORITHM_Q_LEARNING:
      agent.kind = AgentKind::kQLearning;
      break;
    case v1::ALGORITHM_DYNA:
      agent.kind = AgentKind::kDyna;
      break;
    case v1::ALGORITHM_PRIORITIZED_SWEEPING:
      agent.kind = AgentKind::kPs;
      break;
    case v1::ALGORITHM_LOOK_AHEAD_DYNA:
      agent.kind = AgentKind::kLaDyna;
      break;
    default:  // SARSA, and NONE below
      agent.kind = AgentKind::kSarsa;
  }
  const PendulumTask task = *PendulumTask::Create();
  const PendulumTaskOptions& o = task.options();
  v1::SessionOptions options =
      *ToProto(*MakeSessionConfig(task, {"theta", "omega"}, {-o.goal_theta, -o.goal_omega},
                                  {o.goal_theta, o.goal_omega}, agent));
  options.mutable_agent()->set_algorithm(algorithm);
  return options;
}

// -(5 theta^2 + 0.1 omega^2) of the state reached (the action's term left out: data, not a task).
inline double PendulumReward(const double next[2]) {
  return -(5 * next[0] * next[0] + 0.1 * next[1] * next[1]);
}

inline std::vector<v1::Transition> PendulumTransitions(int64_t n, uint64_t seed) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> theta(-M_PI, M_PI),
      omega(-kPendulumMaxVelocity, kPendulumMaxVelocity);
  std::uniform_int_distribution<int> action(0, 2);
  std::vector<v1::Transition> out;
  out.reserve(n);
  for (int64_t i = 0; i < n; ++i) {
    const double s[2] = {theta(rng), omega(rng)};
    const int a = action(rng);
    const double u[1] = {-3.0 + 3.0 * a};
    double next[2];
    if (!dynamics.Step(s, u, next).ok()) std::abort();  // finite inputs: cannot fail
    v1::Transition t;
    t.add_state(s[0]);
    t.add_state(s[1]);
    t.set_action(a);
    t.set_reward(PendulumReward(next));
    t.add_next_state(next[0]);
    t.add_next_state(next[1]);
    out.push_back(std::move(t));
  }
  return out;
}

// The first message of a pendulum episode: step `step` starts it in `state`; with a non-empty
// `session` it names the session and the client (the first message of a stream).
inline v1::ControlRequest PendulumStartRequest(const std::string& session,
                                               const std::string& client, uint64_t step,
                                               const double state[2]) {
  v1::ControlRequest request;
  if (!session.empty()) {
    request.mutable_session()->set_name(session);
    request.set_client_id(client);
  }
  request.set_step(step);
  request.set_episode_start(true);
  request.add_state(state[0]);
  request.add_state(state[1]);
  return request;
}

// One step of a pendulum control loop: applies `action` (an index into {-3, 0, 3} V) to `state`,
// which moves to the state reached, and returns the Control request reporting the transition as
// step `step` (previous_state, previous_action, reward, state; the caller sets truncated).
inline v1::ControlRequest PendulumStepRequest(const PendulumDynamics& dynamics, uint64_t step,
                                              int action, double state[2]) {
  const double u[1] = {-3.0 + 3.0 * action};
  double next[2];
  if (!dynamics.Step(absl::MakeConstSpan(state, 2), u, next).ok()) std::abort();  // finite
  v1::ControlRequest request;
  request.set_step(step);
  request.add_previous_state(state[0]);
  request.add_previous_state(state[1]);
  request.set_previous_action(action);
  request.set_reward(PendulumReward(next));
  request.add_state(next[0]);
  request.add_state(next[1]);
  state[0] = next[0];
  state[1] = next[1];
  return request;
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_PENDULUM_SESSIONS_H_
