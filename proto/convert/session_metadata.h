// The `dynamem-session` request metadata: every call that concerns one session carries the
// session's name there (set by the client libraries), so that a proxy can route it without
// decoding the request. SessionNameOf gives the name a request concerns ("" for a request that
// names its session by id, or none) and SessionFieldOf the field it reads. Pure functions,
// thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_SESSION_METADATA_H_
#define DYNAMEM_PROTO_CONVERT_SESSION_METADATA_H_

#include <string>

#include "dynamem/v1/dynamem.pb.h"

namespace dynamem {

inline constexpr char kSessionMetadataKey[] = "dynamem-session";

inline std::string SessionNameOf(const v1::SessionRef& ref) {
  return ref.ref_case() == v1::SessionRef::kName ? ref.name() : "";
}
inline std::string SessionNameOf(const v1::CreateSessionRequest& request) { return request.name(); }
inline std::string SessionNameOf(const v1::RestoreSnapshotRequest& request) {
  return request.has_replace() ? SessionNameOf(request.replace()) : request.new_session();
}
inline std::string SessionNameOf(const v1::SessionHeader& header) { return header.name(); }
// Every other request that concerns one session names it in its `session` field.
template <typename Request>
auto SessionNameOf(const Request& request) -> decltype(request.session(), std::string()) {
  return SessionNameOf(request.session());
}
// The requests that concern no one session (ListSessions, ListSnapshots, DeleteSnapshot).
inline std::string SessionNameOf(const google::protobuf::Message&) { return ""; }

// The request field SessionNameOf reads, for the errors that refuse it.
inline const char* SessionFieldOf(const v1::CreateSessionRequest&) { return "name"; }
inline const char* SessionFieldOf(const v1::RestoreSnapshotRequest& request) {
  return request.has_replace() ? "replace.name" : "new_session";
}
inline const char* SessionFieldOf(const v1::SessionHeader&) { return "header.name"; }
template <typename Request>
auto SessionFieldOf(const Request& request)
    -> decltype(request.session(), static_cast<const char*>(nullptr)) {
  return "session.name";
}
inline const char* SessionFieldOf(const google::protobuf::Message&) { return ""; }

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_SESSION_METADATA_H_
