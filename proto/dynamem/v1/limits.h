// Limits of the dynamem.v1 API that both sides of a channel must agree on.
#ifndef DYNAMEM_PROTO_DYNAMEM_V1_LIMITS_H_
#define DYNAMEM_PROTO_DYNAMEM_V1_LIMITS_H_

namespace dynamem::v1 {

// The largest gRPC message dynamemd and its clients send or receive: an export's header (and an
// import's) carries the whole agent state, up to 2^26 weights (512 MiB), and Predict batches and
// export chunks of high-dimensional sessions exceed gRPC's 4 MiB default too.
inline constexpr int kMaxMessageBytes = 1 << 30;

}  // namespace dynamem::v1

#endif  // DYNAMEM_PROTO_DYNAMEM_V1_LIMITS_H_
