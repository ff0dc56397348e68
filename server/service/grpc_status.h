// The one boundary where the daemon's absl::Status errors become gRPC statuses: the codes map one
// to one (absl's codes are gRPC's) and the message, which names the offending field, is kept.
// Pure function, thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_
#define DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_

#include <string>

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace dynamem::server {

inline grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_
