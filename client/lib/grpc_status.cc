#include "client/lib/grpc_status.h"

#include "proto/convert/status_details.h"

namespace dynamem {

absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return DecodeDetails(static_cast<absl::StatusCode>(status.error_code()), status.error_message(),
                       status.error_details());
}

}  // namespace dynamem
