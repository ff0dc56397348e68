// The arguments and answers of a Session's calls in the daemon's own terms; server/service/
// converts them from and to the API's messages (session_proto.h there). Plain values.
#ifndef DYNAMEM_SERVER_SESSION_SESSION_CALLS_H_
#define DYNAMEM_SERVER_SESSION_SESSION_CALLS_H_

#include <cstdint>
#include <vector>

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
};

struct ControlAnswer {
  uint64_t step = 0;
  int action = -1;  // -1: none, the episode ended
  // Made for this client since its previous answer (Session::Control).
  uint32_t model_updates = 0;
  uint32_t model_discarded = 0;
  uint64_t durable_step = 0;  // the client's highest committed step
};

struct ActAnswer {
  int action = -1;
  std::vector<double> q_values;  // one per action
};

// A forward query of the session's model: the state and an index into its actions.
struct PredictQuery {
  std::vector<double> state;
  int action = 0;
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
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_SESSION_CALLS_H_
