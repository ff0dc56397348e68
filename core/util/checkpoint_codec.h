// The byte encoding of learned state, for checkpoints that a host stores and restores (the
// daemon keeps them in SQLite): fixed-width little-endian integers, doubles as their IEEE-754
// bits (exact, no text formatting), and length-prefixed byte strings; plus the 64-bit checksum
// that seals an agent's checkpoint, shared by the value function's weights
// (QFunction::SaveWeights) and core/rl's agents and sweep queue. CheckpointWriter appends to a
// string it borrows; CheckpointReader borrows the bytes it reads and never reads past them. Both
// are small values used by one thread.
#ifndef DYNAMEM_CORE_UTIL_CHECKPOINT_CODEC_H_
#define DYNAMEM_CORE_UTIL_CHECKPOINT_CODEC_H_

#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace dynamem {

class CheckpointWriter {
 public:
  // Appends to `*out`, which must outlive the writer.
  explicit CheckpointWriter(std::string* out) : out_(out) {}

  void PutU32(uint32_t value);
  void PutU64(uint64_t value);
  void PutI64(int64_t value) { PutU64(static_cast<uint64_t>(value)); }
  // The 64 bits of `value` as they are (NaN payloads, -0 and subnormals included).
  void PutDouble(double value);
  // PutDouble of each value, the string grown once.
  void PutDoubles(absl::Span<const double> values);
  // A u64 length, then the bytes.
  void PutBytes(absl::string_view bytes);

 private:
  std::string* out_;  // borrowed
};

class CheckpointReader {
 public:
  // Reads `bytes`, which must outlive the reader.
  explicit CheckpointReader(absl::string_view bytes) : rest_(bytes) {}

  // Each read takes the next value, or returns DATA_LOSS naming `field` when the bytes end
  // first (nothing is consumed then).
  absl::Status ReadU32(absl::string_view field, uint32_t* value);
  absl::Status ReadU64(absl::string_view field, uint64_t* value);
  absl::Status ReadI64(absl::string_view field, int64_t* value);
  absl::Status ReadDouble(absl::string_view field, double* value);
  // What PutBytes wrote; `*bytes` points into the reader's input.
  absl::Status ReadBytes(absl::string_view field, absl::string_view* bytes);

  size_t remaining() const { return rest_.size(); }
  // DATA_LOSS naming `what` unless every byte has been read.
  absl::Status ExpectEnd(absl::string_view what) const;

 private:
  absl::Status Take(absl::string_view field, size_t n, absl::string_view* taken);

  absl::string_view rest_;
};

// Counts kept in checkpoints (trials, updates, push orders, drops) are below 2^62: a reader
// refuses larger ones as damage, so that counting on after a restore never overflows (2^62
// more increments would take centuries).
constexpr uint64_t kMaxCheckpointCount = (uint64_t{1} << 62) - 1;

// 64-bit FNV-1a of `bytes`. Each byte's step is a bijection of the hash state, so any one
// changed byte changes the hash for certain; other corruptions go unnoticed with a chance of
// about 2^-64. A checksum against damage in storage, not an authenticator.
uint64_t Fingerprint64(absl::string_view bytes);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_UTIL_CHECKPOINT_CODEC_H_
