#include "client/lib/control_loop.h"

#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/grpc_status.h"

namespace dynamem {

bool IsStreamBreak(const absl::Status& status) {
  return absl::IsUnavailable(status) || absl::IsDeadlineExceeded(status) ||
         absl::IsCancelled(status) || absl::IsAborted(status);
}

absl::Status ControlLoopOptions::Validate() const {
  if (client_id.empty()) {
    return absl::InvalidArgumentError("ControlLoopOptions.client_id must be non-empty");
  }
  return absl::OkStatus();
}

ControlLoop::ControlLoop(v1::Dynamem::Stub* stub, std::string address, absl::Duration timeout,
                         v1::SessionRef session, const ControlLoopOptions& options)
    : stub_(stub),
      address_(std::move(address)),
      timeout_(timeout),
      session_(std::move(session)),
      client_id_(options.client_id),
      next_step_(options.first_step) {}

ControlLoop::~ControlLoop() = default;

absl::Status ControlLoop::Open() {
  call_ = std::make_unique<Call>(address_, "Control", timeout_);
  AddSessionMetadata(call_->context(), SessionNameOf(session_));
  first_on_stream_ = true;
  absl::Status status = call_->Start(stub_->PrepareAsyncControl(call_->context(), call_->queue()));
  if (!status.ok()) call_.reset();
  return status;
}

absl::Status ControlLoop::Exchange(v1::ControlRequest request) {
  if (first_on_stream_) {
    *request.mutable_session() = session_;
    request.set_client_id(client_id_);
    // Once reconnected, the old stream may still hold the client id at the server (a broken
    // connection it has not noticed yet): this robot's new stream takes its own id over.
    request.set_take_over(reconnected_);
  }
  absl::Status status = call_->Write(request);
  if (status.ok()) {
    first_on_stream_ = false;
    call_->StartRead(&response_);
    absl::StatusOr<bool> read = call_->AwaitRead();
    if (!read.ok()) {
      status = read.status();
    } else if (!*read) {
      status = call_->Finish();
      if (status.ok()) {
        status = absl::UnavailableError(
            absl::StrCat("Control: ", address_, " ended the stream without answering"));
      }
    } else if (response_.step() != request.step()) {
      status = absl::InternalError(absl::StrCat("Control: the server answered step ",
                                                response_.step(), " to step ", request.step()));
    }
  }
  if (!status.ok()) {
    call_.reset();
    return status;
  }
  previous_state_.assign(request.state().begin(), request.state().end());
  previous_action_ = response_.action();
  if (response_.durable_step() > durable_step_) durable_step_ = response_.durable_step();
  while (!unacknowledged_.empty() && unacknowledged_.front().step() <= durable_step_) {
    unacknowledged_.pop_front();
  }
  return absl::OkStatus();
}

absl::Status ControlLoop::CheckOpen(absl::string_view method) const {
  if (call_ != nullptr) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat("ControlLoop.", method, ": the stream to ",
                                                    address_, " broke; call Reconnect() first"));
}

absl::StatusOr<int> ControlLoop::Send(v1::ControlRequest request, bool in_episode_after) {
  if (!request.episode_start()) {
    request.mutable_previous_state()->Add(previous_state_.begin(), previous_state_.end());
    request.set_previous_action(previous_action_);
  }
  request.set_step(next_step_++);
  unacknowledged_.push_back(request);
  if (absl::Status s = Exchange(std::move(request)); !s.ok()) {
    if (IsStreamBreak(s)) {
      in_episode_ = in_episode_after;  // the step stands; Reconnect resends it
    } else {
      unacknowledged_.pop_back();  // refused: as if it had not been sent
    }
    return s;
  }
  in_episode_ = in_episode_after;
  return response_.action();
}

absl::StatusOr<int> ControlLoop::Start(absl::Span<const double> state) {
  if (in_episode_) {
    return absl::FailedPreconditionError("ControlLoop.Start: an episode is running; End it first");
  }
  if (absl::Status s = CheckOpen("Start"); !s.ok()) return s;
  v1::ControlRequest request;
  request.mutable_state()->Add(state.begin(), state.end());
  request.set_episode_start(true);
  return Send(std::move(request), /*in_episode_after=*/true);
}

absl::StatusOr<int> ControlLoop::Step(double reward, absl::Span<const double> state) {
  if (!in_episode_) {
    return absl::FailedPreconditionError("ControlLoop.Step: no episode is running; Start one");
  }
  if (absl::Status s = CheckOpen("Step"); !s.ok()) return s;
  v1::ControlRequest request;
  request.mutable_state()->Add(state.begin(), state.end());
  request.set_reward(reward);
  return Send(std::move(request), /*in_episode_after=*/true);
}

absl::Status ControlLoop::End(double reward, absl::Span<const double> state, bool terminal) {
  return End(reward, state, terminal, v1::ENDING_UNSPECIFIED);
}

absl::Status ControlLoop::End(double reward, absl::Span<const double> state, v1::Ending ending) {
  return End(reward, state, /*terminal=*/true, ending);
}

absl::Status ControlLoop::End(double reward, absl::Span<const double> state, bool terminal,
                              v1::Ending ending) {
  if (!in_episode_) {
    return absl::FailedPreconditionError("ControlLoop.End: no episode is running; Start one");
  }
  if (absl::Status s = CheckOpen("End"); !s.ok()) return s;
  v1::ControlRequest request;
  request.mutable_state()->Add(state.begin(), state.end());
  request.set_reward(reward);
  request.set_terminal(terminal);
  request.set_truncated(!terminal);
  request.set_ending(ending);
  return Send(std::move(request), /*in_episode_after=*/false).status();
}

absl::StatusOr<int> ControlLoop::Reconnect() {
  call_.reset();
  reconnected_ = true;
  if (absl::Status s = Open(); !s.ok()) return s;
  // A copy: each answer may move the watermark and drop resent steps from the deque.
  const std::vector<v1::ControlRequest> resend(unacknowledged_.begin(), unacknowledged_.end());
  int action = -1;
  for (const v1::ControlRequest& request : resend) {
    if (absl::Status s = Exchange(request); !s.ok()) return s;
    action = response_.action();
  }
  return action;
}

absl::Status ControlLoop::Close() {
  if (call_ == nullptr) {
    if (unacknowledged_.empty()) return absl::OkStatus();
    return absl::FailedPreconditionError(absl::StrCat(
        "Control: the stream broke with ", unacknowledged_.size(),
        " steps not known to be durable; Reconnect() to send them again before Close()"));
  }
  absl::Status status = call_->WritesDone();
  if (status.ok()) status = call_->Finish();
  call_.reset();
  if (status.ok()) {  // the server finishes only once every step is durable
    durable_step_ = last_step();
    unacknowledged_.clear();
  }
  return status;
}

}  // namespace dynamem
