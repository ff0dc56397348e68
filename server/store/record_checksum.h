// The checksum of a stored record other than a log row (row_checksum.h has those): a session,
// checkpoint, snapshot, watermark or log start row, XXH3-64 over its fields in a fixed order,
// each integer as 8 bytes little-endian and each string or blob preceded by its length, so that a
// changed bit, or bytes moved from one field to the next, reads as damaged. Stored as the row's
// column `checksum` (the 64 bits as a signed SQLite integer). Thread-compatible value type.
#ifndef DYNAMEM_SERVER_STORE_RECORD_CHECKSUM_H_
#define DYNAMEM_SERVER_STORE_RECORD_CHECKSUM_H_

#include <cstdint>
#include <cstring>

#include "absl/strings/string_view.h"
#include "server/store/store.h"
#define XXH_STATIC_LINKING_ONLY
#include "xxhash.h"

namespace dynamem::server {

class RecordChecksum {
 public:
  RecordChecksum() { XXH3_64bits_reset(&state_); }

  RecordChecksum& Add(int64_t value) {
    unsigned char bytes[8];
    for (int b = 0; b < 8; ++b) {
      bytes[b] = static_cast<unsigned char>(static_cast<uint64_t>(value) >> (8 * b));
    }
    XXH3_64bits_update(&state_, bytes, sizeof(bytes));
    return *this;
  }
  RecordChecksum& Add(absl::string_view bytes) {
    Add(static_cast<int64_t>(bytes.size()));
    XXH3_64bits_update(&state_, bytes.data(), bytes.size());
    return *this;
  }

  int64_t Value() const {
    const uint64_t digest = XXH3_64bits_digest(&state_);
    int64_t stored;
    std::memcpy(&stored, &digest, 8);
    return stored;
  }

 private:
  XXH3_state_t state_;
};

// The checksum column of each table (schema.h), over the fields the store reads back. A session
// row's covers its log_size, so every group commit writes it anew. A watermark row's leaves its
// owner out, so that a restore copies the rows of snapshot_watermarks into watermarks as they are.
inline int64_t SessionChecksum(const SessionRecord& r) {
  return RecordChecksum()
      .Add(r.id)
      .Add(r.name)
      .Add(r.options)
      .Add(r.created_unix_micros)
      .Add(r.log_size)
      .Add(r.request_id)
      .Value();
}
// The forms taking `agent_state` checksum those bytes in place of the record's own (left empty
// by the store, which writes and reads large agent states a chunk at a time).
inline int64_t CheckpointChecksum(int64_t session, const CheckpointRecord& c,
                                  absl::string_view agent_state) {
  return RecordChecksum()
      .Add(session)
      .Add(agent_state)
      .Add(c.log_size)
      .Add(c.created_unix_micros)
      .Add(c.steps)
      .Add(c.episodes)
      .Add(c.ingested)
      .Value();
}
inline int64_t CheckpointChecksum(int64_t session, const CheckpointRecord& c) {
  return CheckpointChecksum(session, c, c.agent_state);
}
// A snapshot's counters are covered when any is not zero, so that the rows written before they
// existed (all zero) keep their checksums.
inline int64_t SnapshotChecksum(const SnapshotRecord& s, absl::string_view agent_state) {
  RecordChecksum checksum;
  checksum.Add(s.id)
      .Add(s.name)
      .Add(s.session_name)
      .Add(s.options)
      .Add(agent_state)
      .Add(s.log_size)
      .Add(s.created_unix_micros)
      .Add(s.request_id);
  const SessionCounters& c = s.counters;
  if (c.steps != 0 || c.episodes != 0 || c.ingested != 0) {
    checksum.Add(c.steps).Add(c.episodes).Add(c.ingested);
  }
  return checksum.Value();
}
inline int64_t SnapshotChecksum(const SnapshotRecord& s) {
  return SnapshotChecksum(s, s.agent_state);
}
// A log start's leaves its owner out, like a watermark's, so that snapshot and restore copy it.
inline int64_t LogStartChecksum(int64_t start, absl::string_view prelude) {
  return RecordChecksum().Add(start).Add(prelude).Value();
}
inline int64_t WatermarkChecksum(absl::string_view client_id, int64_t seq) {
  return RecordChecksum().Add(client_id).Add(seq).Value();
}

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_STORE_RECORD_CHECKSUM_H_
