// SessionManager's arguments and answers (server/session/manager_calls.h) to and from their API
// messages: session references, sessions, snapshots, restores, clients' watermarks and an
// export's header. A session's options are carried as the serialized dynamem.v1.SessionOptions
// (the form the store keeps); FromProto of a message serializes them, ToProto parses them and
// answers DATA_LOSS when they do not parse. Copies only: the manager checks the values. Pure
// functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_ADMIN_H_
#define DYNAMEM_PROTO_CONVERT_ADMIN_H_

#include <vector>

#include "absl/status/status.h"
#include "dynamem/v1/dynamem.pb.h"
#include "server/session/manager_calls.h"

namespace dynamem {

server::SessionRef FromProto(const v1::SessionRef& in);
void ToProto(const server::SessionRef& ref, v1::SessionRef* out);

server::SessionInfo FromProto(const v1::Session& in);
absl::Status ToProto(const server::SessionInfo& session, v1::Session* out);
// Its id, its name and the finding; no options (they may be what is damaged).
void ToProto(const server::QuarantinedSession& session, v1::Session* out);

server::NewSession FromProto(const v1::CreateSessionRequest& in);
absl::Status ToProto(const server::NewSession& session, v1::CreateSessionRequest* out);

std::vector<server::ClientMark> FromProto(
    const google::protobuf::RepeatedPtrField<v1::ClientWatermark>& in);
void ToProto(const std::vector<server::ClientMark>& marks,
             google::protobuf::RepeatedPtrField<v1::ClientWatermark>* out);

server::SnapshotInfo FromProto(const v1::Snapshot& in);
void ToProto(const server::SnapshotInfo& snapshot, v1::Snapshot* out);

server::NewSnapshot FromProto(const v1::CreateSnapshotRequest& in);
void ToProto(const server::NewSnapshot& snapshot, v1::CreateSnapshotRequest* out);

server::SnapshotRestore FromProto(const v1::RestoreSnapshotRequest& in);
void ToProto(const server::SnapshotRestore& restore, v1::RestoreSnapshotRequest* out);

server::SessionHeader FromProto(const v1::SessionHeader& in);
absl::Status ToProto(const server::SessionHeader& header, v1::SessionHeader* out);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_ADMIN_H_
