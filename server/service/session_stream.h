// A session's export and import as the ExportSession and ImportSession streams' chunks
// (dynamem.v1.SessionChunk), one chunk at a time, so that no message exceeds a few MiB whatever
// the session's size: the header, the agent state in parts of at most kAgentStatePart bytes
// when it is larger than that (SessionHeader.agent_state_size), then the log in batches of at
// most SessionManager::kChunkTransitions transitions and about kChunkBytes.
//
// The clients' watermarks follow the agent state in chunks of at most kClientsPart when there
// are more than that (SessionHeader.client_count).
//
// ExportStream reads the log from the store a batch at a time (SessionManager::ExportCursor),
// so that an export holds the agent state and one batch. ImportStream checks each chunk as it
// comes (the order, the sizes the header announces, each transition as Ingest checks it, and
// the memory budget for the transitions so far, so that an import past the budget is refused
// before it is all sent) and stages the transitions in the store as they come (Store::Stage),
// so that it holds one batch, never the whole log; Finish makes the session of them
// (SessionManager::Import), and an import that fails or is dropped before drops what it staged.
// Neither is thread-safe: one stream each.
#ifndef DYNAMEM_SERVER_SERVICE_SESSION_STREAM_H_
#define DYNAMEM_SERVER_SERVICE_SESSION_STREAM_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/rl/remote_task.h"
#include "core/rl/transition.h"
#include "dynamem/v1/dynamem.pb.h"
#include "server/session/manager_calls.h"
#include "server/session/session_manager.h"

namespace dynamem::server {

// The largest part of an agent state in one chunk, and the largest state sent in the header.
inline constexpr size_t kAgentStatePart = size_t{1} << 20;
// The largest agent state an import takes (SessionHeader.agent_state_size).
inline constexpr uint64_t kMaxAgentStateBytes = uint64_t{1} << 30;
// The most client watermarks in one chunk; an export with more sends them in chunks.
inline constexpr size_t kClientsPart = 4096;
// The most clients an import takes (SessionHeader.client_count).
inline constexpr uint64_t kMaxImportClients = uint64_t{1} << 20;

class ExportStream {
 public:
  // The export of the session `ref` names, as of now (a consistent cut).
  static absl::StatusOr<std::unique_ptr<ExportStream>> Begin(SessionManager& manager,
                                                             const SessionRef& ref);
  // The next chunk into `*chunk`; false (and `*chunk` untouched) once the stream is complete.
  // ABORTED (SESSION_CLOSED) when the session was replaced or deleted meanwhile.
  absl::StatusOr<bool> Next(v1::SessionChunk* chunk);

 private:
  explicit ExportStream(std::unique_ptr<SessionManager::ExportCursor> cursor)
      : cursor_(std::move(cursor)) {}
  std::unique_ptr<SessionManager::ExportCursor> cursor_;
  bool header_sent_ = false;
  size_t state_sent_ = 0;    // bytes of the agent state sent in parts
  size_t clients_sent_ = 0;  // client watermarks sent in chunks
  bool done_ = false;
};

class ImportStream {
 public:
  explicit ImportStream(SessionManager* manager) : manager_(manager) {}
  // Drops what the stream staged, unless Finish made a session of it.
  ~ImportStream();
  ImportStream(const ImportStream&) = delete;
  ImportStream& operator=(const ImportStream&) = delete;
  // Takes the next chunk of the stream; INVALID_ARGUMENT naming the field when it is out of
  // order or over what the header announces (the import is then over).
  absl::Status Add(v1::SessionChunk chunk);
  // Whether a header was added (the first chunk must be it).
  bool has_header() const { return has_header_; }
  const SessionHeader& header() const { return header_; }
  // Once the client half-closed: the new session. INVALID_ARGUMENT when the stream ended short
  // of what its header announced.
  absl::StatusOr<std::shared_ptr<Session>> Finish();

 private:
  absl::Status AddHeader(const v1::SessionHeader& header);
  absl::Status AddStatePart(const std::string& part);
  absl::Status AddClients(const v1::ClientWatermarkBatch& batch);
  absl::Status AddTransitions(const v1::TransitionBatch& batch);

  SessionManager* const manager_;
  bool has_header_ = false;
  std::unique_ptr<RemoteTask> task_;  // of the header's options: checks each batch
  SessionHeader header_;              // its agent_state gathers the parts
  uint64_t state_size_ = 0;           // announced in parts; 0: inline
  uint64_t client_count_ = 0;         // announced in chunks; 0: in the header
  uint64_t clients_added_ = 0;        // of them, in the chunks so far
  int64_t staging_ = 0;               // the store's staging area; 0: none yet
  uint64_t staged_ = 0;               // transitions staged so far
  size_t chunks_ = 0;                 // added so far
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_SESSION_STREAM_H_
