#include "proto/convert/chunk_checksum.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "proto/convert/status_details.h"
#include "xxhash.h"

namespace dynamem {

uint64_t ChunkChecksum(const v1::SessionChunk& chunk) {
  std::string bytes(1, '\0');
  if (chunk.has_header()) {
    bytes[0] = 1;
    chunk.header().AppendToString(&bytes);
  } else if (chunk.has_transitions()) {
    bytes[0] = 2;
    chunk.transitions().AppendToString(&bytes);
  } else if (chunk.has_agent_state_part()) {
    bytes[0] = 3;
    bytes += chunk.agent_state_part();
  } else if (chunk.has_clients()) {
    bytes[0] = 4;
    chunk.clients().AppendToString(&bytes);
  }
  const uint64_t digest = XXH3_64bits(bytes.data(), bytes.size());
  return digest == 0 ? 1 : digest;
}

void SealChunk(v1::SessionChunk* chunk) { chunk->set_checksum(ChunkChecksum(*chunk)); }

absl::Status CheckChunk(const v1::SessionChunk& chunk, absl::string_view field) {
  if (chunk.checksum() == 0) return absl::OkStatus();
  const uint64_t expected = ChunkChecksum(chunk);
  if (chunk.checksum() == expected) return absl::OkStatus();
  return WithField(
      absl::DataLossError(absl::StrCat(field, " is ", absl::Hex(chunk.checksum(), absl::kZeroPad16),
                                       ", the chunk's content gives ",
                                       absl::Hex(expected, absl::kZeroPad16), " (damaged)")),
      field);
}

}  // namespace dynamem
