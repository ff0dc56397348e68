// AsyncCall: one streaming RPC driven through its own CompletionQueue, so that every wait for a
// message has a deadline of its own. (A synchronous stream has one deadline for the whole call;
// a robot's Control stream lives for hours, yet a step without an answer must fail quickly.)
// Start, Write, Read, WritesDone and Finish each wait for their own completion, up to the
// timeout; a Read may stay outstanding while Writes go out, which Ingest's pipelining needs.
// After a timeout the call is cancelled and every later operation returns that error.
//
// Stream is the generated PrepareAsync* result: grpc::ClientAsyncReaderWriterInterface<W, R>,
// grpc::ClientAsyncReaderInterface<R> or grpc::ClientAsyncWriterInterface<W>; a member that the
// stream type lacks is simply never instantiated. Owns the context, the queue and the stream;
// the destructor cancels a call that is still open and drains the queue. Internal to
// client/lib. Not thread-safe: one thread drives a call.
#ifndef DYNAMEM_CLIENT_LIB_ASYNC_CALL_H_
#define DYNAMEM_CLIENT_LIB_ASYNC_CALL_H_

#include <cassert>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/lib/grpc_status.h"
#include "grpcpp/grpcpp.h"

namespace dynamem {

template <typename Stream>
class AsyncCall {
 public:
  // `address` and `what` (e.g. "Control") only word the timeout message.
  AsyncCall(std::string address, std::string what, absl::Duration timeout)
      : address_(std::move(address)), what_(std::move(what)), timeout_(timeout) {}
  AsyncCall(const AsyncCall&) = delete;
  AsyncCall& operator=(const AsyncCall&) = delete;

  ~AsyncCall() {
    if (stream_ != nullptr && !finished_) {
      context_.TryCancel();
      if (!ops_[kFinish].active) {
        ops_[kFinish].active = true;
        stream_->Finish(&final_status_, &ops_[kFinish]);
      }
    }
    // Every started operation completes once the call is cancelled or finished.
    while (AnyActive()) Next(absl::InfiniteFuture());
    queue_.Shutdown();
    void* tag;
    bool ok;
    while (queue_.Next(&tag, &ok)) {
    }
  }

  grpc::ClientContext* context() { return &context_; }
  grpc::CompletionQueue* queue() { return &queue_; }

  // Takes the stream from the stub's PrepareAsync* method (called with context() and queue())
  // and starts the call.
  absl::Status Start(std::unique_ptr<Stream> stream) {
    stream_ = std::move(stream);
    ops_[kStart].active = true;
    stream_->StartCall(&ops_[kStart]);
    if (absl::Status s = Await(kStart); !s.ok()) return s;
    return ops_[kStart].ok ? absl::OkStatus() : Broken();
  }

  // Writes one message and waits until the transport has taken it (not until the server read
  // it). A broken stream gives the call's final status.
  template <typename Message>
  absl::Status Write(const Message& message) {
    if (!error_.ok()) return error_;
    ops_[kWrite].active = true;
    stream_->Write(message, &ops_[kWrite]);
    if (absl::Status s = Await(kWrite); !s.ok()) return s;
    return ops_[kWrite].ok ? absl::OkStatus() : Broken();
  }

  // Starts reading the next message into *message, which must stay alive until the read is
  // taken (AwaitRead or TakeRead). At most one read is outstanding.
  template <typename Message>
  void StartRead(Message* message) {
    assert(!read_started_);
    read_started_ = true;
    ops_[kRead].active = true;
    stream_->Read(message, &ops_[kRead]);
  }
  bool read_started() const { return read_started_; }

  // Waits for the started read: true when a message arrived, false when the stream ended (then
  // Finish tells why).
  absl::StatusOr<bool> AwaitRead() {
    assert(read_started_);
    if (absl::Status s = Await(kRead); !s.ok()) return s;
    read_started_ = false;
    return ops_[kRead].ok;
  }

  // Handles the completions that are already there, without waiting; then, if the started read
  // has completed, takes it like AwaitRead. nullopt while it is still outstanding.
  std::optional<bool> TakeRead() {
    while (error_.ok() && Next(absl::Now())) {
    }
    if (!read_started_ || ops_[kRead].active) return std::nullopt;
    read_started_ = false;
    return ops_[kRead].ok;
  }

  // Tells the server that no more messages follow (client and bidi streams).
  absl::Status WritesDone() {
    if (!error_.ok()) return error_;
    ops_[kWritesDone].active = true;
    stream_->WritesDone(&ops_[kWritesDone]);
    if (absl::Status s = Await(kWritesDone); !s.ok()) return s;
    return ops_[kWritesDone].ok ? absl::OkStatus() : Broken();
  }

  // Waits for the server's final status (once every message has been read, or to learn why
  // the stream broke).
  absl::Status Finish() {
    if (!finished_) {
      if (!error_.ok()) return error_;
      if (!ops_[kFinish].active) {
        ops_[kFinish].active = true;
        stream_->Finish(&final_status_, &ops_[kFinish]);
      }
      if (absl::Status s = Await(kFinish); !s.ok()) return s;
      finished_ = true;
    }
    return FromGrpcStatus(final_status_);
  }

 private:
  enum Op { kStart, kRead, kWrite, kWritesDone, kFinish, kNumOps };
  // The tag of an operation is the address of its entry.
  struct Pending {
    bool active = false;
    bool ok = false;
  };

  bool AnyActive() const {
    for (const Pending& op : ops_) {
      if (op.active) return true;
    }
    return false;
  }

  // Handles one completion; false when none came before `deadline`.
  bool Next(absl::Time deadline) {
    void* tag;
    bool ok;
    const grpc::CompletionQueue::NextStatus status =
        queue_.AsyncNext(&tag, &ok, absl::ToChronoTime(deadline));
    if (status != grpc::CompletionQueue::GOT_EVENT) return false;
    Pending* op = static_cast<Pending*>(tag);
    op->active = false;
    op->ok = ok;
    return true;
  }

  // Waits up to the timeout for `op`, handling whatever else completes meanwhile.
  absl::Status Await(Op op) {
    const absl::Time deadline = absl::Now() + timeout_;
    while (ops_[op].active) {
      if (!Next(deadline)) {
        context_.TryCancel();
        error_ = absl::DeadlineExceededError(absl::StrCat(
            what_, ": no answer from ", address_, " within ", absl::FormatDuration(timeout_)));
        return error_;
      }
    }
    return absl::OkStatus();
  }

  // The status of a stream that ended early: the server's, or UNAVAILABLE when it said OK.
  absl::Status Broken() {
    absl::Status status = Finish();
    if (!status.ok()) return status;
    return absl::UnavailableError(
        absl::StrCat(what_, ": the stream to ", address_, " ended early"));
  }

  std::string address_;
  std::string what_;
  absl::Duration timeout_;
  grpc::ClientContext context_;
  grpc::CompletionQueue queue_;
  std::unique_ptr<Stream> stream_;
  Pending ops_[kNumOps];
  bool read_started_ = false;
  bool finished_ = false;
  grpc::Status final_status_;
  absl::Status error_;  // set by a timeout: the call was cancelled
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_ASYNC_CALL_H_
