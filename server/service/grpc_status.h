// The one boundary where the daemon's absl::Status errors become gRPC statuses: the codes map one
// to one (absl's codes are gRPC's) and the message, which names the offending field, is kept, cut
// to its first kMaxStatusMessageBytes: gRPC sends it in a trailer, percent-encoded, and clients
// refuse trailers over 8 KB (a message echoing a 20 000-byte name reached the client as
// RESOURCE_EXHAUSTED instead of its status). Pure function, thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_
#define DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "grpcpp/support/status.h"

namespace dynamem::server {

inline constexpr size_t kMaxStatusMessageBytes = 1024;

inline grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  const absl::string_view message = status.message();
  std::string text(message.substr(0, kMaxStatusMessageBytes));
  if (message.size() > kMaxStatusMessageBytes) {
    absl::StrAppend(&text, "... (", message.size() - kMaxStatusMessageBytes, " more bytes)");
  }
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::move(text));
}

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_
