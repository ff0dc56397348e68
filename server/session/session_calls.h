// The arguments and answers of a Session's calls in the daemon's own terms; dynamem_wire
// converts them from and to the API's messages (proto/convert/session_calls.h). Plain values.
#ifndef DYNAMEM_SERVER_SESSION_SESSION_CALLS_H_
#define DYNAMEM_SERVER_SESSION_SESSION_CALLS_H_

#include <cstdint>
#include <vector>

#include "core/rl/transition.h"

namespace dynamem::server {

// One observation of a control loop (dynamem.v1.ControlRequest without its stream fields).
struct ControlStep {
  uint64_t step = 0;  // numbered from 1 per client
  std::vector<double> state;
  bool episode_start = false;  // `state` starts an episode; the fields below are unused
  bool terminal = false;       // the episode ended in `state` (a goal or a failure)
  bool truncated = false;      // the episode was cut off in `state`
  // The transition that led to `state`.
  double reward = 0.0;
  std::vector<double> previous_state;
  int previous_action = 0;
  Ending ending = Ending::kUnsaid;  // when terminal: in a goal or by a failure
  friend bool operator==(const ControlStep& a, const ControlStep& b) {
    return a.step == b.step && a.state == b.state && a.episode_start == b.episode_start &&
           a.terminal == b.terminal && a.ending == b.ending && a.truncated == b.truncated &&
           a.reward == b.reward && a.previous_state == b.previous_state &&
           a.previous_action == b.previous_action;
  }
};

struct ControlAnswer {
  uint64_t step = 0;
  int action = -1;  // -1: none, the episode ended
  // Made for this client since its previous answer (Session::Control).
  uint32_t model_updates = 0;
  uint32_t model_discarded = 0;
  uint64_t durable_step = 0;  // the client's highest committed step
  friend bool operator==(const ControlAnswer& a, const ControlAnswer& b) {
    return a.step == b.step && a.action == b.action && a.model_updates == b.model_updates &&
           a.model_discarded == b.model_discarded && a.durable_step == b.durable_step;
  }
};

struct ActAnswer {
  int action = -1;
  std::vector<double> q_values;  // one per action
  friend bool operator==(const ActAnswer& a, const ActAnswer& b) {
    return a.action == b.action && a.q_values == b.q_values;
  }
};

// A forward query of the session's model: the state and an index into its actions.
struct PredictQuery {
  std::vector<double> state;
  int action = 0;
  friend bool operator==(const PredictQuery& a, const PredictQuery& b) {
    return a.state == b.state && a.action == b.action;
  }
};

// The session's counters (dynamem.v1.Stats documents each); the agent's are 0 without one.
struct SessionStats {
  uint64_t memory_samples = 0;
  uint64_t repeats = 0;
  uint64_t logged_transitions = 0;
  uint64_t steps = 0;
  uint64_t episodes = 0;
  uint64_t ingested = 0;
  uint64_t real_updates = 0;
  uint64_t model_updates = 0;
  uint64_t discarded = 0;
  double mean_step_us = 0.0;
  double max_step_us = 0.0;
  double epsilon = 0.0;
  int64_t last_checkpoint_unix_micros = 0;
  uint64_t refused_updates = 0;
  double q_min = 0.0;  // both 0 before the first update
  double q_max = 0.0;
  uint64_t estimated_bytes = 0;  // Session::estimated_bytes
  friend bool operator==(const SessionStats& a, const SessionStats& b) {
    return a.memory_samples == b.memory_samples && a.repeats == b.repeats &&
           a.logged_transitions == b.logged_transitions && a.steps == b.steps &&
           a.episodes == b.episodes && a.ingested == b.ingested &&
           a.real_updates == b.real_updates && a.model_updates == b.model_updates &&
           a.discarded == b.discarded && a.mean_step_us == b.mean_step_us &&
           a.max_step_us == b.max_step_us && a.epsilon == b.epsilon &&
           a.last_checkpoint_unix_micros == b.last_checkpoint_unix_micros &&
           a.refused_updates == b.refused_updates && a.q_min == b.q_min && a.q_max == b.q_max &&
           a.estimated_bytes == b.estimated_bytes;
  }
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_SESSION_CALLS_H_
