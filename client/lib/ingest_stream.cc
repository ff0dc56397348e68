#include "client/lib/ingest_stream.h"

#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dynamem {

IngestStream::IngestStream(std::string address, v1::SessionRef session, std::string client_id,
                           std::unique_ptr<Call> call)
    : address_(std::move(address)),
      session_(std::move(session)),
      client_id_(std::move(client_id)),
      call_(std::move(call)) {}

// The call goes first: ending it completes the read still pending, which fills response_ when an
// acknowledgement has arrived unread (members are destroyed in reverse order, response_ first).
IngestStream::~IngestStream() { call_.reset(); }

absl::Status IngestStream::Take(bool got_message) {
  if (!got_message) {
    ended_ = true;
    end_status_ = call_->Finish();
    if (end_status_.ok()) {
      end_status_ = absl::UnavailableError(absl::StrCat("Ingest: ", address_,
                                                        " ended the stream at durable batch ",
                                                        durable_sequence_, " of ", last_sequence_));
    }
    return end_status_;
  }
  if (response_.durable_sequence() > durable_sequence_) {
    durable_sequence_ = response_.durable_sequence();
  }
  stored_ += response_.stored();
  call_->StartRead(&response_);
  return absl::OkStatus();
}

absl::Status IngestStream::Send(uint64_t sequence, absl::Span<const v1::Transition> transitions) {
  if (sequence <= last_sequence_) {
    return absl::InvalidArgumentError(absl::StrCat("IngestStream.Send: sequence ", sequence,
                                                   " is not above the last one sent, ",
                                                   last_sequence_));
  }
  if (ended_) return end_status_;
  v1::IngestRequest request;
  *request.mutable_session() = session_;
  request.set_client_id(client_id_);
  request.set_sequence(sequence);
  request.mutable_transitions()->Add(transitions.begin(), transitions.end());
  if (absl::Status s = call_->Write(request); !s.ok()) return s;
  last_sequence_ = sequence;
  if (!call_->read_started()) call_->StartRead(&response_);
  while (std::optional<bool> read = call_->TakeRead()) {
    if (absl::Status s = Take(*read); !s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::Status IngestStream::WaitDurable(uint64_t sequence) {
  if (sequence > last_sequence_) {
    return absl::InvalidArgumentError(absl::StrCat("IngestStream.WaitDurable: batch ", sequence,
                                                   " was not sent (last: ", last_sequence_, ")"));
  }
  while (durable_sequence_ < sequence) {
    if (ended_) return end_status_;
    absl::StatusOr<bool> read = call_->AwaitRead();
    if (!read.ok()) return read.status();
    if (absl::Status s = Take(*read); !s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::Status IngestStream::Close() {
  if (ended_) return end_status_;
  if (absl::Status s = call_->WritesDone(); !s.ok()) return s;
  // After the half-close the server acknowledges what is left and ends the stream.
  while (true) {
    if (!call_->read_started()) call_->StartRead(&response_);
    absl::StatusOr<bool> read = call_->AwaitRead();
    if (!read.ok()) return read.status();
    if (!*read) break;
    if (absl::Status s = Take(true); !s.ok()) return s;
  }
  if (absl::Status s = call_->Finish(); !s.ok()) return s;
  if (durable_sequence_ < last_sequence_) {
    return absl::DataLossError(
        absl::StrCat("Ingest: ", address_, " closed the stream with batches up to ",
                     durable_sequence_, " durable, ", last_sequence_, " sent"));
  }
  return absl::OkStatus();
}

}  // namespace dynamem
