// The one boundary where the daemon's absl::Status errors become gRPC statuses: the codes map one
// to one (absl's codes are gRPC's); the message, which names the offending field, is kept, cut
// to its first kMaxStatusMessageBytes (gRPC sends it in a trailer, percent-encoded, and clients
// refuse trailers over 8 KB); the reason, the refused field and the retry delay go into the
// grpc-status-details-bin trailer (proto/convert/status_details.h). Pure function, thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_
#define DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "grpcpp/support/status.h"
#include "proto/convert/status_details.h"

namespace dynamem::server {

inline constexpr size_t kMaxStatusMessageBytes = 1024;

inline grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  const absl::string_view message = status.message();
  std::string text(message.substr(0, kMaxStatusMessageBytes));
  if (message.size() > kMaxStatusMessageBytes) {
    absl::StrAppend(&text, "... (", message.size() - kMaxStatusMessageBytes, " more bytes)");
  }
  std::string details = EncodeDetails(status, text);
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::move(text),
                      std::move(details));
}

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_GRPC_STATUS_H_
