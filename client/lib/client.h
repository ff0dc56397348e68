// dynamem::Client: the C++ API of a dynamemd daemon (proto/dynamem/v1/dynamem.proto), one
// typed method per RPC returning absl::Status / absl::StatusOr, each call with a deadline. The
// requests and answers are the API's own messages (dynamem::v1); a session is named by a
// v1::SessionRef (SessionName / SessionId below). Errors are the server's statuses with the
// same code and message (the message names the offending field) and its machine-readable
// details, read with ReasonOf, FieldOf and RetryDelayOf (proto/convert/status_details.h); or
// UNAVAILABLE / DEADLINE_EXCEEDED naming the address when the daemon cannot be reached in time.
//
// The streams have classes of their own: ControlLoop (a robot's control loop,
// client/lib/control_loop.h), IngestStream (batches of logged transitions,
// client/lib/ingest_stream.h); Export and Import move a whole session to and from a file
// (format in client/lib/session_file.h).
//
// Ownership: a Client owns its channel and stub; the ControlLoops and IngestStreams it opens
// borrow the stub, so the Client must outlive them. The token and the TLS credentials are the
// channel's, so every call and every stream, reopened or not, carries them. Thread safety: every
// Client method may be called from several threads at once (gRPC stubs are thread-safe); a
// ControlLoop or an IngestStream is driven by one thread.
#ifndef DYNAMEM_CLIENT_LIB_CLIENT_H_
#define DYNAMEM_CLIENT_LIB_CLIENT_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "client/lib/control_loop.h"
#include "client/lib/ingest_stream.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "dynamem/v1/dynamem.pb.h"
#include "proto/convert/status_details.h"

namespace dynamem {

struct ClientOptions {
  // The daemon's address, HOST:PORT. Default "127.0.0.1:50051" (dynamemd's default).
  std::string address = "127.0.0.1:50051";
  // The deadline of Connect and of each unary call, and the longest wait for any one message
  // of a stream (a Control step's answer, an Ingest acknowledgement, an Export chunk). Default
  // 10 s. > 0.
  absl::Duration timeout = absl::Seconds(10);

  // The bearer token sent with every call, streams and their reconnects included
  // (`authorization: Bearer TOKEN`), for a daemon run with --auth_tokens. Default empty: the
  // contents of `token_file` (surrounding whitespace dropped) when it is set, else the
  // environment variable DYNAMEM_TOKEN, else no token. Printable ASCII without spaces.
  std::string token;
  std::string token_file;
  // TLS, for a daemon run with --tls_cert: on when any of the three is set. `tls_ca`: PEM file
  // of the CAs that sign the daemon's certificate (empty: the system's roots); `tls_cert` and
  // `tls_key`: PEM files of the client's own certificate and key, for a daemon that requires
  // one (--tls_client_ca). Default empty: plaintext.
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;

  // Connect asks the daemon's GetServerInfo and compares it with this library's versions
  // (dynamem/v1/version.h): another API major version fails the connect; another daemon
  // version or API minor version is one warning line on stderr, unless this is false. Default
  // true.
  bool warn_version_mismatch = true;

  // INVALID_ARGUMENT naming the field for an empty address, a timeout <= 0, both a token and
  // a token file, or a TLS certificate without its key.
  absl::Status Validate() const;
  bool tls() const { return !tls_ca.empty() || !tls_cert.empty() || !tls_key.empty(); }
};

// The line that says how `info` differs from this library's versions ("" when it does not),
// e.g. "dynamemd at HOST:PORT is 0.2.0 (dynamem.v1 API 1.3); this client is 0.1.0 (API 1.1)".
std::string VersionMismatch(const v1::ServerInfo& info, absl::string_view address);

// A SessionRef by name or by id.
v1::SessionRef SessionName(absl::string_view name);
v1::SessionRef SessionId(uint64_t id);

class Client {
 public:
  // Opens a channel to options.address and waits up to options.timeout until it is connected:
  // UNAVAILABLE naming the address when it is not (no daemon there, or not yet, or a TLS
  // handshake it refused); NOT_FOUND naming a token or TLS file that cannot be read. Then
  // checks the daemon's versions (ClientOptions::warn_version_mismatch): FAILED_PRECONDITION
  // for another API major version. A daemon that refuses GetServerInfo (a token it does not
  // know) is not checked: the calls that follow get its refusal.
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const ClientOptions& options);
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  // Sessions. CreateSession: ALREADY_EXISTS for a taken name, INVALID_ARGUMENT naming the
  // option that the server rejects.
  absl::StatusOr<v1::Session> CreateSession(const std::string& name,
                                            const v1::SessionOptions& options) const;
  absl::StatusOr<v1::Session> GetSession(const v1::SessionRef& session) const;
  // Every session (all pages), in name order.
  absl::StatusOr<std::vector<v1::Session>> ListSessions() const;
  // Deletes the session, its memory and its checkpoint (its snapshots are kept).
  absl::Status DeleteSession(const v1::SessionRef& session) const;
  // Repairs a quarantined session (admin): drops what of it cannot be read and serves it again.
  absl::StatusOr<v1::RepairSessionResponse> RepairSession(const v1::SessionRef& session) const;

  // The agent's action for `state`: greedy, or epsilon-greedy when `explore`.
  absl::StatusOr<v1::ActResponse> Act(const v1::SessionRef& session, absl::Span<const double> state,
                                      bool explore) const;
  // The forward model (s, a) -> (s', r), one prediction per query, in order.
  absl::StatusOr<std::vector<v1::Prediction>> Predict(
      const v1::SessionRef& session, absl::Span<const v1::PredictQuery> queries) const;
  // The lead-ins of `target`, one per action, in action order.
  absl::StatusOr<std::vector<v1::LeadIn>> LeadIn(const v1::SessionRef& session,
                                                 absl::Span<const double> target) const;
  absl::StatusOr<v1::Stats> GetStats(const v1::SessionRef& session) const;
  // The session's numbering of `client_id`'s Control steps and Ingest batches.
  absl::StatusOr<v1::ClientState> GetClient(const v1::SessionRef& session,
                                            const std::string& client_id) const;

  // Snapshots: named point-in-time copies of a session.
  absl::StatusOr<v1::Snapshot> CreateSnapshot(const v1::SessionRef& session,
                                              const std::string& name) const;
  // Every snapshot (all pages), in name order.
  absl::StatusOr<std::vector<v1::Snapshot>> ListSnapshots() const;
  // Into a new session called `new_session`.
  absl::StatusOr<v1::Session> RestoreSnapshot(const std::string& snapshot,
                                              const std::string& new_session) const;
  // Replacing the memory, agent and options of the existing session `replace`.
  absl::StatusOr<v1::Session> RestoreSnapshotInto(const std::string& snapshot,
                                                  const v1::SessionRef& replace) const;
  absl::Status DeleteSnapshot(const std::string& snapshot) const;

  // Writes the session's ExportSession stream to the file `path` (client/lib/session_file.h),
  // through a temporary file renamed at the end, so `path` is complete or untouched. Returns
  // the number of transitions written.
  absl::StatusOr<uint64_t> Export(const v1::SessionRef& session, const std::string& path) const;
  // Reads an export file into a new session called `new_name` (empty: the name in the file).
  // The file is checked while it is streamed; a damaged one is DATA_LOSS naming the file, and
  // the server creates no session from an incomplete stream.
  absl::StatusOr<v1::Session> Import(const std::string& path, const std::string& new_name) const;

  // The daemon's place in its fleet of replicas (docs/scaling.md), and a move to another
  // (admin): the step of a rebalance after which it stops serving the sessions it no longer owns.
  absl::StatusOr<v1::Replica> GetReplica() const;
  absl::StatusOr<v1::Replica> SetReplica(const v1::Replica& replica) const;
  // Writes a consistent copy of the daemon's whole database (BackupDatabase) to the file `path`,
  // checked against the stream's trailer (its size and XXH3-64: DATA_LOSS naming the file when
  // they differ), and durable when it returns (DurableFile: `path` is the complete copy or
  // untouched). Needs the admin role on every session. Returns the trailer.
  absl::StatusOr<v1::BackupTrailer> Backup(const std::string& path) const;

  // Opens the Control stream of `session` for a control loop (see ControlLoop).
  // INVALID_ARGUMENT for invalid options. With options.first_step 0 it first asks GetClient
  // where the client_id's steps go on (NOT_FOUND for an unknown session then); otherwise the
  // errors of the session itself (NOT_FOUND, ...) come with the first step.
  absl::StatusOr<std::unique_ptr<ControlLoop>> OpenControl(const v1::SessionRef& session,
                                                           const ControlLoopOptions& options) const;
  // Opens an Ingest stream into `session` under `client_id` (non-empty; see IngestStream).
  absl::StatusOr<std::unique_ptr<IngestStream>> OpenIngest(const v1::SessionRef& session,
                                                           const std::string& client_id) const;

  // The daemon's versions, features and uptime.
  absl::StatusOr<v1::ServerInfo> GetServerInfo() const;

  const ClientOptions& options() const { return options_; }

 private:
  template <typename Request, typename Response>
  using UnaryMethod = grpc::Status (v1::Dynamem::Stub::*)(grpc::ClientContext*, const Request&,
                                                          Response*);

  Client(const ClientOptions& options, std::shared_ptr<grpc::Channel> channel);
  // Every page of a List call, into `out`.
  template <typename Request, typename Response, typename Item>
  absl::Status ListAll(UnaryMethod<Request, Response> method,
                       google::protobuf::RepeatedPtrField<Item>* (Response::*items)(),
                       std::vector<Item>* out) const;
  // A unary call with the per-call deadline, its status converted.
  template <typename Request, typename Response>
  absl::Status Call(UnaryMethod<Request, Response> method, const Request& request,
                    Response* response) const;

  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Dynamem::Stub> stub_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_CLIENT_H_
