// Which replica of a sharded fleet owns a session: the replica numbered
// CRC-32(name) mod replicas, CRC-32 being the IEEE 802.3 one of zlib's crc32 over the name's
// bytes, which is also HAProxy's `crc32` converter, so that a proxy routes a call with
// `req.hdr(dynamem-session),crc32,mod(N)` exactly as dynamemd and `dynamem` place the session
// (docs/scaling.md). Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_REPLICA_H_
#define DYNAMEM_PROTO_CONVERT_REPLICA_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace dynamem {

// The most replicas a fleet may have.
inline constexpr uint32_t kMaxReplicas = 1024;

// zlib's CRC-32 of the bytes of `name`.
uint32_t Crc32Of(absl::string_view name);
// The owner, in [0, replicas), of the session `name`: Crc32Of(name) % replicas; replicas >= 1.
inline uint32_t OwnerOf(absl::string_view name, uint32_t replicas) {
  return Crc32Of(name) % replicas;
}

// A daemon's place in its fleet: replica `index` of `count` (default: the only one). An index
// equal to count is a replica leaving the fleet (`dynamem rebalance` to a shorter list), which
// owns no session.
struct ReplicaPlace {
  uint32_t count = 1;
  uint32_t index = 0;
  bool Owns(absl::string_view name) const { return OwnerOf(name, count) == index; }
  bool leaving() const { return index == count; }
};

// OK if count is in [1, kMaxReplicas] and index below count (or equal to it, a leaving replica,
// with `allow_leaving`); otherwise INVALID_ARGUMENT naming `count_field` or `index_field`.
absl::Status CheckReplicaPlace(const ReplicaPlace& place, absl::string_view count_field,
                               absl::string_view index_field, bool allow_leaving = false);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_REPLICA_H_
