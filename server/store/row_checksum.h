// The checksum of one stored log row (server/store/schema.h: transitions, snapshot_transitions):
// XXH3-64 over the row's index, its state and next_state blobs as stored, its action, its
// reward's bits and its terminal code (TerminalCode), so that a changed bit in any of them, or a
// row moved to another index, reads as damaged instead of as another transition. Stored as the
// column `checksum` (the 64 bits as a signed SQLite integer). Pure function, thread-safe.
#ifndef DYNAMEM_SERVER_STORE_ROW_CHECKSUM_H_
#define DYNAMEM_SERVER_STORE_ROW_CHECKSUM_H_

#include <cstdint>
#include <cstring>

#include "absl/strings/string_view.h"
#include "core/rl/transition.h"
// The state's definition, to keep it on the stack (xxhash.h's documented way; the library is the
// system's, the same the definition comes from).
#define XXH_STATIC_LINKING_ONLY
#include "xxhash.h"

namespace dynamem::server {

// The column `terminal` of a log row: 0 the episode goes on, 1 it ended (how not said), 2 in a
// goal, 3 by a failure, so that a row of a transition without an ending reads and checks as it
// always did.
inline int64_t TerminalCode(const Termination& t) {
  return t.terminal ? 1 + static_cast<int64_t>(t.ending) : 0;
}

inline int64_t RowChecksum(int64_t idx, absl::string_view state, int64_t action, double reward,
                           absl::string_view next_state, int64_t terminal_code) {
  // The fixed-size fields little-endian, as the blobs are (double_blob.h), so that a file moved
  // to another machine checks the same; then the blobs, whose lengths are in the head.
  unsigned char head[8 * 5 + 1];
  uint64_t reward_bits;
  std::memcpy(&reward_bits, &reward, 8);
  const uint64_t fields[5] = {static_cast<uint64_t>(idx), static_cast<uint64_t>(action),
                              reward_bits, state.size(), next_state.size()};
  for (int f = 0; f < 5; ++f) {
    for (int b = 0; b < 8; ++b) head[8 * f + b] = static_cast<unsigned char>(fields[f] >> (8 * b));
  }
  head[40] = static_cast<unsigned char>(terminal_code);
  XXH3_state_t hash;
  XXH3_64bits_reset(&hash);
  XXH3_64bits_update(&hash, head, sizeof(head));
  XXH3_64bits_update(&hash, state.data(), state.size());
  XXH3_64bits_update(&hash, next_state.data(), next_state.size());
  const uint64_t digest = XXH3_64bits_digest(&hash);
  int64_t stored;
  std::memcpy(&stored, &digest, 8);
  return stored;
}

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_STORE_ROW_CHECKSUM_H_
