// The machine-readable part of dynamem's errors on both sides of the wire. Inside the daemon and
// the client library an error is an absl::Status; its reason (a stable UPPER_SNAKE_CASE name,
// ErrorInfo.reason), the request field it refuses (INVALID_ARGUMENT) and the delay to wait
// before a retry (UNAVAILABLE) ride on it as payloads. On the wire they are the standard
// `grpc-status-details-bin` trailer, a dynamem.v1.RpcStatus (proto/dynamem/v1/errors.proto).
// EncodeDetails and DecodeDetails convert between the two; an error without a reason gets the
// default reason of its code. Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_STATUS_DETAILS_H_
#define DYNAMEM_PROTO_CONVERT_STATUS_DETAILS_H_

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"

namespace dynamem {

// The reasons, listed with their codes and meaning in docs/api.md. Stable across releases. An
// error given none has INVALID_FIELD (INVALID_ARGUMENT) or its code's name ("INTERNAL").
namespace reason {
inline constexpr absl::string_view kInvalidField = "INVALID_FIELD";
inline constexpr absl::string_view kSessionNotFound = "SESSION_NOT_FOUND";
inline constexpr absl::string_view kSnapshotNotFound = "SNAPSHOT_NOT_FOUND";
inline constexpr absl::string_view kSessionExists = "SESSION_EXISTS";
inline constexpr absl::string_view kSnapshotExists = "SNAPSHOT_EXISTS";
inline constexpr absl::string_view kRequestIdReused = "REQUEST_ID_REUSED";
// ABORTED: a call with the same request_id is still running; retry after RetryInfo for its answer.
inline constexpr absl::string_view kRequestInProgress = "REQUEST_IN_PROGRESS";
inline constexpr absl::string_view kClientIdInUse = "CLIENT_ID_IN_USE";
inline constexpr absl::string_view kSessionMetadataMismatch = "SESSION_METADATA_MISMATCH";
inline constexpr absl::string_view kClientTakenOver = "CLIENT_TAKEN_OVER";
inline constexpr absl::string_view kSessionClosed = "SESSION_CLOSED";
inline constexpr absl::string_view kSessionReloaded = "SESSION_RELOADED";
// DATA_LOSS: the stored session is damaged; it is kept as it is until repaired or restored.
inline constexpr absl::string_view kSessionQuarantined = "SESSION_QUARANTINED";
inline constexpr absl::string_view kNoAgent = "NO_AGENT";
inline constexpr absl::string_view kQuotaExceeded = "QUOTA_EXCEEDED";
// RESOURCE_EXHAUSTED: the memory a session asked for could not be allocated; the sessions'
// estimated bytes are at the daemon's --memory_budget_bytes.
inline constexpr absl::string_view kOutOfMemory = "OUT_OF_MEMORY";
inline constexpr absl::string_view kMemoryBudgetExceeded = "MEMORY_BUDGET_EXCEEDED";
inline constexpr absl::string_view kStoreUnavailable = "STORE_UNAVAILABLE";
inline constexpr absl::string_view kShuttingDown = "SHUTTING_DOWN";
// UNAVAILABLE: the daemon listens but is still loading its sessions at start.
inline constexpr absl::string_view kLoading = "LOADING";
// UNAUTHENTICATED: the call carried no bearer token, or one the daemon does not know.
inline constexpr absl::string_view kMissingToken = "MISSING_TOKEN";
inline constexpr absl::string_view kUnknownToken = "UNKNOWN_TOKEN";
// PERMISSION_DENIED: the token's role, or its session patterns, do not cover the call.
inline constexpr absl::string_view kRoleRequired = "ROLE_REQUIRED";
// Sharding (docs/scaling.md). FAILED_PRECONDITION: the session belongs to another replica of
// the fleet (the message names its index). UNAVAILABLE: the session is here but belongs to
// another replica, to which it is being moved; retry after RetryInfo.
inline constexpr absl::string_view kWrongReplica = "WRONG_REPLICA";
inline constexpr absl::string_view kSessionMoving = "SESSION_MOVING";
}  // namespace reason

inline constexpr absl::string_view kErrorDomain = "dynamem.v1";

// An INVALID_ARGUMENT whose message is "<field> <what>" and whose field is `field`.
absl::Status InvalidField(absl::string_view field, absl::string_view what);

// `status` with its reason, field or retry delay set (an OK status stays OK).
absl::Status WithReason(absl::Status status, absl::string_view reason);
absl::Status WithField(absl::Status status, absl::string_view field);
absl::Status WithRetryDelay(absl::Status status, absl::Duration delay);

// `status` with `prefix` (context such as "batch 3: ") before its message, its code, payloads
// and field kept.
absl::Status Prefixed(absl::string_view prefix, const absl::Status& status);
// An error about a field of the message found at `parent` in the request: its message and
// field path are prefixed with "parent." (InField("header", "options.model.k must ...")).
absl::Status InField(absl::string_view parent, const absl::Status& status);

// The reason of an error: its own, or its code's default (empty for OK).
std::string ReasonOf(const absl::Status& status);
// The refused field: its own, or for INVALID_ARGUMENT the field path its message opens with
// ("options.agent.alpha must be ...").
std::optional<std::string> FieldOf(const absl::Status& status);
// The retry delay: its own, or for UNAVAILABLE a default of one second.
std::optional<absl::Duration> RetryDelayOf(const absl::Status& status);

// A serialized dynamem.v1.RpcStatus of `status` with `message` (the one sent, which may be cut
// shorter than the status' own), for grpc::Status' error_details; empty for OK.
std::string EncodeDetails(const absl::Status& status, absl::string_view message);
// The status of `code` and `message` with the payloads of the serialized RpcStatus `details`
// (what a client received); unknown or unparsable details are ignored.
absl::Status DecodeDetails(absl::StatusCode code, absl::string_view message,
                           absl::string_view details);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_STATUS_DETAILS_H_
