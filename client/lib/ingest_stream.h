// IngestStream: batches of transitions (logged data, other robots) into one session over the
// Ingest stream, pipelined: Send writes a batch and returns without waiting for its
// acknowledgement, which comes once the batch is on the server's disk; WaitDurable(sequence)
// waits for that. Batches of a client_id are numbered by the caller, increasing (gaps
// allowed); the server acknowledges a batch at or below the client_id's watermark without
// storing it again, so resending an unacknowledged batch on a new stream is safe and an
// interrupted import can be repeated under the same client_id.
//
// Ownership: opened by Client::OpenIngest; borrows the Client's stub (the Client must outlive
// it) and owns its stream. The destructor cancels an open stream; Close() ends it cleanly.
// Thread safety: none; one thread drives an IngestStream.
#ifndef DYNAMEM_CLIENT_LIB_INGEST_STREAM_H_
#define DYNAMEM_CLIENT_LIB_INGEST_STREAM_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "client/lib/async_call.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem {

class IngestStream {
 public:
  IngestStream(const IngestStream&) = delete;
  IngestStream& operator=(const IngestStream&) = delete;
  ~IngestStream();

  // Writes batch `sequence` (> the previous one sent, INVALID_ARGUMENT otherwise) and takes
  // the acknowledgements that have arrived meanwhile. A broken stream gives the server's error
  // (e.g. INVALID_ARGUMENT naming a transition's field).
  absl::Status Send(uint64_t sequence, absl::Span<const v1::Transition> transitions);
  // Waits until every batch up to `sequence` is durable; each acknowledgement may take up to
  // the Client's timeout.
  absl::Status WaitDurable(uint64_t sequence);
  // Half-closes the stream, takes the remaining acknowledgements and the server's status.
  absl::Status Close();

  // Every batch up to and including this one is on the server's disk.
  uint64_t durable_sequence() const { return durable_sequence_; }
  // Transitions stored by the acknowledged batches (resent batches store none).
  uint64_t stored() const { return stored_; }
  uint64_t last_sequence() const { return last_sequence_; }

 private:
  friend class Client;
  using Call =
      AsyncCall<grpc::ClientAsyncReaderWriterInterface<v1::IngestRequest, v1::IngestResponse>>;

  IngestStream(std::string address, v1::SessionRef session, std::string client_id,
               std::unique_ptr<Call> call);
  // Takes one read's result: an acknowledgement (then reads on), or the end of the stream.
  absl::Status Take(bool got_message);

  std::string address_;
  v1::SessionRef session_;
  std::string client_id_;
  std::unique_ptr<Call> call_;
  v1::IngestResponse response_;
  bool ended_ = false;       // the server ended the stream before the half-close
  absl::Status end_status_;  // why (never OK)
  uint64_t last_sequence_ = 0;
  uint64_t durable_sequence_ = 0;
  uint64_t stored_ = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_INGEST_STREAM_H_
