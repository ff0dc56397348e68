// ControlLoop: a robot's control loop over the Control stream, one message each way per step:
//
//   action = loop.Start(state);                       // an episode begins
//   action = loop.Step(reward, state);                // after each action, while it goes on
//   loop.End(reward, state, terminal);                // its last transition
//
// the Agent interface of core/rl/agent.h, with the learning done by the server's agent. Steps
// are numbered per client_id (ControlLoopOptions), which lets the server store each transition
// once even when it is sent twice.
//
// Durability and reconnecting: every answer carries the server's durable watermark
// (durable_step()); the loop keeps every step above it, and after a broken stream (UNAVAILABLE,
// DEADLINE_EXCEEDED, a restarted daemon) Reconnect() opens a new stream and sends them again in
// order, so the server's log misses nothing. Close() returns OK only once the server has every
// step on disk. What a crash loses: when the daemon crashes, the steps above its watermark,
// unless this loop resends them; when this process crashes, the steps above the watermark it
// last heard of (they were only in its memory). A restarted robot opens its loop with the same
// client_id and, by default, goes on numbering after the last step the server accepted from it
// (ControlLoopOptions.first_step).
//
// Ownership: opened by Client::OpenControl; borrows the Client's stub (the Client must outlive
// it) and owns its stream. The destructor cancels an open stream; Close() ends it cleanly.
// Thread safety: none; one thread drives a ControlLoop.
#ifndef DYNAMEM_CLIENT_LIB_CONTROL_LOOP_H_
#define DYNAMEM_CLIENT_LIB_CONTROL_LOOP_H_

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "client/lib/async_call.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem {

struct ControlLoopOptions {
  // Names this control loop (a robot) for the server's deduplication. Required, non-empty.
  std::string client_id;
  // The number of the first step sent; each later one is one more. Default 0: one more than
  // the last step the server accepted from this client_id (Client::GetClient; 1 for a new
  // one), so that a restarted robot goes on where it was. A number given must be above every
  // step this client_id sent before: those would be taken for resends and not learned.
  uint64_t first_step = 0;

  // INVALID_ARGUMENT naming the field.
  absl::Status Validate() const;
};

// True for the errors of a broken stream, after which Reconnect() resends the step (it may not
// have arrived); false for a step the server refused and for OK.
bool IsStreamBreak(const absl::Status& status);

class ControlLoop {
 public:
  ControlLoop(const ControlLoop&) = delete;
  ControlLoop& operator=(const ControlLoop&) = delete;
  ~ControlLoop();

  // Begins an episode in `state`; returns the action to apply (an index into the session's
  // actions). FAILED_PRECONDITION while an episode is running.
  absl::StatusOr<int> Start(absl::Span<const double> state);
  // The reward of the last action and the state it led to; returns the next action.
  // FAILED_PRECONDITION outside an episode.
  absl::StatusOr<int> Step(double reward, absl::Span<const double> state);
  // The episode's last transition: `terminal` when `state` is a goal state, false when a step
  // limit cut the episode short. FAILED_PRECONDITION outside an episode.
  absl::Status End(double reward, absl::Span<const double> state, bool terminal);
  // The same for an episode that ended in `state` (terminal), saying how: v1::ENDING_GOAL or
  // v1::ENDING_FAILURE (ControlRequest.ending).
  absl::Status End(double reward, absl::Span<const double> state, v1::Ending ending);
  // Each of the three fails with the stream's error when the stream breaks (IsStreamBreak:
  // UNAVAILABLE, DEADLINE_EXCEEDED, CANCELLED, ABORTED): the step stands (numbered, the episode
  // advanced) and Reconnect() sends it again with the others above the watermark; until then the
  // three are FAILED_PRECONDITION. A step the server refuses (INVALID_ARGUMENT naming the field,
  // NOT_FOUND for the session, ...) is dropped and the episode left as it was; the server
  // closes the stream then too, so Reconnect() before going on. Each step carries its whole
  // transition (the previous observation and the action answered for it), so a daemon that
  // lost it learns it as it was.

  // Opens a new stream and sends every step above durable_step() again, in order. Returns the
  // action answered for the newest of them (what to apply now, when the break interrupted a
  // Start or Step), or -1 when none was resent or the newest ended an episode.
  absl::StatusOr<int> Reconnect();
  // Half-closes the stream and waits for the server's status, which comes once every step
  // sent is durable: OK means no crash can lose any of them (durable_step() is then
  // last_step()). After a break with steps not known durable: FAILED_PRECONDITION (Reconnect
  // first).
  absl::Status Close();

  // The server's answer to the last step (its model updates, discarded answers, watermark).
  const v1::ControlResponse& last_response() const { return response_; }
  // Every step up to and including this one is on the server's disk.
  uint64_t durable_step() const { return durable_step_; }
  // The number of the last step sent; 0 before the first.
  uint64_t last_step() const { return next_step_ - 1; }
  // Steps kept for resending (above the watermark).
  size_t unacknowledged() const { return unacknowledged_.size(); }
  bool in_episode() const { return in_episode_; }

 private:
  friend class Client;
  using Call =
      AsyncCall<grpc::ClientAsyncReaderWriterInterface<v1::ControlRequest, v1::ControlResponse>>;

  ControlLoop(v1::Dynamem::Stub* stub, std::string address, absl::Duration timeout,
              v1::SessionRef session, const ControlLoopOptions& options);
  // Opens a stream (the next message written carries the session and the client_id).
  absl::Status Open();
  // FAILED_PRECONDITION after a break, until Reconnect.
  absl::Status CheckOpen(absl::string_view method) const;
  // Completes `request` with the previous observation and its action, numbers it, keeps it for
  // resending and exchanges it; the episode is then running or not as `in_episode_after`
  // says, unless the server refused the step.
  absl::StatusOr<int> Send(v1::ControlRequest request, bool in_episode_after);
  // End of both kinds: the ending goes with a terminal step.
  absl::Status End(double reward, absl::Span<const double> state, bool terminal, v1::Ending ending);
  // Writes `request` and waits for its answer into response_; advances the previous
  // observation and the watermark.
  absl::Status Exchange(v1::ControlRequest request);

  v1::Dynamem::Stub* stub_;  // borrowed from the Client
  std::string address_;
  absl::Duration timeout_;
  v1::SessionRef session_;
  std::string client_id_;
  std::unique_ptr<Call> call_;  // null after a break, until Reconnect
  bool first_on_stream_ = true;
  bool reconnected_ = false;  // Reconnect was called: new streams take the client id over
  uint64_t next_step_;
  uint64_t durable_step_ = 0;
  std::deque<v1::ControlRequest> unacknowledged_;
  v1::ControlResponse response_;
  bool in_episode_ = false;
  // The last answered observation and the action answered for it: the start of the next
  // step's transition (ControlRequest.previous_state, previous_action).
  std::vector<double> previous_state_;
  int previous_action_ = -1;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_CONTROL_LOOP_H_
