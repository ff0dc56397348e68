// The translation of a session's API options (dynamem.v1.SessionOptions) into core/'s objects: the
// Task the agent learns (state space, actions, goal), the LLR model's options and the agent's
// configuration. This is the one place where the proto's documented defaults become core/'s
// defaults, and where every option is checked: errors are INVALID_ARGUMENT with the field's path
// in the proto ("options.state[1].lower must be < upper ..."). Pure functions; RemoteTask is
// immutable and thread-safe.
#ifndef DYNAMEM_SERVER_SESSION_SESSION_OPTIONS_H_
#define DYNAMEM_SERVER_SESSION_SESSION_OPTIONS_H_

#include <memory>
#include <optional>
#include <random>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/agent_factory.h"
#include "core/rl/learned_model.h"
#include "core/rl/task.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem::server {

// The task of a session whose system runs at the client: the server knows its state space,
// actions and (optionally) goal region, not its reward or start state. Start writes the middle
// of the state space (only an Environment calls it, and the server has none); Reward returns 0
// (sessions predict the reward with the model; the known-reward option is not offered).
class RemoteTask final : public Task {
 public:
  // `goal_lower`/`goal_upper` empty: no state is terminal. Arguments are validated by
  // MakeSessionConfig.
  RemoteTask(StateSpace space, const std::vector<std::vector<double>>& actions,
             std::vector<double> goal_lower, std::vector<double> goal_upper);

  void Start(std::mt19937_64& rng, absl::Span<double> state) const override;
  double Reward(absl::Span<const double> state, int action,
                absl::Span<const double> next_state) const override;
  // Inside the open goal box, periodic dimensions wrapped into [lower, upper) first.
  bool IsTerminal(absl::Span<const double> state) const override;

 private:
  std::vector<double> goal_lower_;
  std::vector<double> goal_upper_;
};

// Everything a Session is built from.
struct SessionConfig {
  std::unique_ptr<RemoteTask> task;
  // The LLR model's options (interval limit included); used for the session's own model when the
  // agent has none, and inside config.agent otherwise.
  LearnedModelOptions model;
  // Unset for ALGORITHM_NONE (a model-only session).
  std::optional<AgentConfig> agent;
};

// Checks `options` (the message names the field under "options.") and applies the defaults.
absl::StatusOr<SessionConfig> MakeSessionConfig(const v1::SessionOptions& options);

// A name (of a session, a snapshot, a client) or a request id: 1 to 128 bytes of printable ASCII
// without spaces. INVALID_ARGUMENT naming `field` otherwise.
absl::Status CheckName(absl::string_view name, absl::string_view field);

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_SESSION_OPTIONS_H_
