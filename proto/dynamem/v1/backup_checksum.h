// The checksum of a BackupDatabase stream (dynamem.proto, BackupTrailer.xxh3_64): XXH3-64, seed
// 0, over the file's bytes in order. Both sides of the call compute it the same way, so it lives
// beside the API. Callers link Debian's libxxhash (-lxxhash). Thread-compatible.
#ifndef DYNAMEM_PROTO_DYNAMEM_V1_BACKUP_CHECKSUM_H_
#define DYNAMEM_PROTO_DYNAMEM_V1_BACKUP_CHECKSUM_H_

#include <cstdint>

#include "absl/strings/string_view.h"
// The state's definition, to keep it in the object (xxhash.h's documented way).
#define XXH_STATIC_LINKING_ONLY
#include "xxhash.h"

namespace dynamem::v1 {

// The largest `data` of one BackupDatabaseResponse.
inline constexpr int kBackupChunkBytes = 1 << 20;

class BackupChecksum {
 public:
  BackupChecksum() { XXH3_64bits_reset(&state_); }
  void Update(absl::string_view bytes) {
    XXH3_64bits_update(&state_, bytes.data(), bytes.size());
    size_ += bytes.size();
  }
  uint64_t digest() const { return XXH3_64bits_digest(&state_); }
  uint64_t size() const { return size_; }

 private:
  XXH3_state_t state_;
  uint64_t size_ = 0;
};

}  // namespace dynamem::v1

#endif  // DYNAMEM_PROTO_DYNAMEM_V1_BACKUP_CHECKSUM_H_
