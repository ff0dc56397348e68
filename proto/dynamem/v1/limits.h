// Limits of the dynamem.v1 API that both sides of a channel must agree on.
#ifndef DYNAMEM_PROTO_DYNAMEM_V1_LIMITS_H_
#define DYNAMEM_PROTO_DYNAMEM_V1_LIMITS_H_

namespace dynamem::v1 {

// The largest gRPC message dynamemd and its clients send or receive, and the most the daemon's
// --max_receive_message_bytes can be raised to: export and import travel in chunks of about
// 1 MiB, but a Predict batch of a high-dimensional session or an export header holding many
// clients' watermarks can pass gRPC's 4 MiB default.
inline constexpr int kMaxMessageBytes = 1 << 30;

}  // namespace dynamem::v1

#endif  // DYNAMEM_PROTO_DYNAMEM_V1_LIMITS_H_
