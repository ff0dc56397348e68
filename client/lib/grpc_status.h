// The client library's one translation of a gRPC status into an absl::Status: both use the
// google.rpc.Code numbers, so the code maps 1:1, the message is kept as the server wrote it
// (it names the offending field), and the details of its grpc-status-details-bin trailer become
// the status' payloads (ReasonOf, FieldOf, RetryDelayOf of proto/convert/status_details.h).
// Not one of the library's public headers, which expose no grpc::Status: client/lib decodes
// every answer with it, and so do the tests that call a raw stub. Pure and thread-safe.
#ifndef DYNAMEM_CLIENT_LIB_GRPC_STATUS_H_
#define DYNAMEM_CLIENT_LIB_GRPC_STATUS_H_

#include <string>

#include "absl/status/status.h"
#include "grpcpp/client_context.h"
#include "grpcpp/support/status.h"
#include "proto/convert/session_metadata.h"

namespace dynamem {

absl::Status FromGrpcStatus(const grpc::Status& status);

// Names the session a call concerns in its metadata (dynamem-session), unless `name` is empty
// (a session named by id, or none).
inline void AddSessionMetadata(grpc::ClientContext* context, const std::string& name) {
  if (!name.empty()) context->AddMetadata(kSessionMetadataKey, name);
}

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_GRPC_STATUS_H_
