// The arguments and answers of SessionManager's calls in the daemon's own terms (as
// session_calls.h has them for a Session's calls); dynamem_wire converts them from and to the
// API's messages (proto/convert/admin.h). A session's options travel as the API's serialized
// dynamem.v1.SessionOptions, the form the store keeps, and are decoded once, into core's
// SessionConfig, by proto/convert/stored_options.h. Plain values.
#ifndef DYNAMEM_SERVER_SESSION_MANAGER_CALLS_H_
#define DYNAMEM_SERVER_SESSION_MANAGER_CALLS_H_

#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"

namespace dynamem::server {

// A session named by its id or by its name (dynamem.v1.SessionRef).
struct SessionRef {
  enum class By { kNothing, kName, kId };
  By by = By::kNothing;
  std::string name;  // for kName
  uint64_t id = 0;   // for kId

  static SessionRef Named(std::string name) { return {By::kName, std::move(name), 0}; }
  static SessionRef WithId(uint64_t id) { return {By::kId, "", id}; }
  friend bool operator==(const SessionRef& a, const SessionRef& b) {
    return a.by == b.by && a.name == b.name && a.id == b.id;
  }
};

// A session as the API shows it (dynamem.v1.Session).
struct SessionInfo {
  uint64_t id = 0;
  std::string name;
  std::string options;  // serialized dynamem.v1.SessionOptions
  int64_t created_unix_micros = 0;
  friend bool operator==(const SessionInfo& a, const SessionInfo& b) {
    return a.id == b.id && a.name == b.name && a.options == b.options &&
           a.created_unix_micros == b.created_unix_micros;
  }
};

// A stored session that was found damaged and is not served (dynamem.v1.Session with its
// quarantine).
struct QuarantinedSession {
  int64_t id = 0;
  std::string name;
  absl::Status finding;  // DATA_LOSS naming the table and row
};

// What a new session is made of (dynamem.v1.CreateSessionRequest).
struct NewSession {
  std::string name;
  std::string options;     // serialized dynamem.v1.SessionOptions
  std::string request_id;  // empty: none
};

// A client's numbering, as a session's watermarks hold it (dynamem.v1.ClientWatermark): its
// highest committed Control step and Ingest batch, 0 for none.
struct ClientMark {
  std::string client_id;
  uint64_t control_step = 0;
  uint64_t ingest_sequence = 0;
  friend bool operator==(const ClientMark& a, const ClientMark& b) {
    return a.client_id == b.client_id && a.control_step == b.control_step &&
           a.ingest_sequence == b.ingest_sequence;
  }
};

// A snapshot as the API lists it (dynamem.v1.Snapshot), without its content.
struct SnapshotInfo {
  uint64_t id = 0;
  std::string name;
  std::string session_name;  // the session it was taken of, at the time
  uint64_t logged_transitions = 0;
  int64_t created_unix_micros = 0;
  friend bool operator==(const SnapshotInfo& a, const SnapshotInfo& b) {
    return a.id == b.id && a.name == b.name && a.session_name == b.session_name &&
           a.logged_transitions == b.logged_transitions &&
           a.created_unix_micros == b.created_unix_micros;
  }
};

// dynamem.v1.CreateSnapshotRequest.
struct NewSnapshot {
  SessionRef session;
  std::string name;
  std::string request_id;  // empty: none
};

// dynamem.v1.RestoreSnapshotRequest: the snapshot into a new session, or over an existing one.
struct SnapshotRestore {
  enum class Target { kNothing, kNewSession, kReplace };
  std::string snapshot;
  Target target = Target::kNothing;
  std::string new_session;  // for kNewSession
  SessionRef replace;       // for kReplace
  std::string request_id;   // empty: none
};

// The first chunk of an export (dynamem.v1.SessionHeader): the session's name and options, the
// agent's learned state, the number of transitions that follow, and its clients' numbering.
struct SessionHeader {
  uint32_t format_version = 0;
  std::string name;
  std::string options;  // serialized dynamem.v1.SessionOptions
  std::string agent_state;
  uint64_t logged_transitions = 0;
  std::vector<ClientMark> clients;
  std::string request_id;  // of an import; empty: none
  // What the transitions compacted away before the log's start left in the memory (the
  // store's LogStart): how many were exact repeats and their least and largest reward
  // (infinities for none); and the indices into the transitions that follow of those that were
  // repeats when learned.
  uint64_t compacted_repeats = 0;
  double compacted_reward_min = std::numeric_limits<double>::infinity();
  double compacted_reward_max = -std::numeric_limits<double>::infinity();
  std::vector<uint64_t> repeated_transitions;
  friend bool operator==(const SessionHeader& a, const SessionHeader& b) {
    return a.format_version == b.format_version && a.name == b.name && a.options == b.options &&
           a.agent_state == b.agent_state && a.logged_transitions == b.logged_transitions &&
           a.clients == b.clients && a.request_id == b.request_id &&
           a.compacted_repeats == b.compacted_repeats &&
           a.compacted_reward_min == b.compacted_reward_min &&
           a.compacted_reward_max == b.compacted_reward_max &&
           a.repeated_transitions == b.repeated_transitions;
  }
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_MANAGER_CALLS_H_
