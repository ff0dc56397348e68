// The checksum of an export stream's chunk (v1::SessionChunk.checksum): XXH3-64 over a byte
// naming the chunk's kind (1 header, 2 transitions, 3 an agent state part, 4 clients) and its
// content.
// The daemon seals every chunk it exports and checks every chunk it imports; the export file
// (client/lib/session_file.h) holds sealed chunks. Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_CHUNK_CHECKSUM_H_
#define DYNAMEM_PROTO_CONVERT_CHUNK_CHECKSUM_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem {

// The checksum `chunk` should carry; never 0 (0 means none: a digest of 0 is taken as 1).
uint64_t ChunkChecksum(const v1::SessionChunk& chunk);
// Sets chunk->checksum.
void SealChunk(v1::SessionChunk* chunk);
// OK when `chunk` carries no checksum or the right one; else DATA_LOSS whose message opens with
// `field` (e.g. "chunks[3].checksum") and names what was expected.
absl::Status CheckChunk(const v1::SessionChunk& chunk, absl::string_view field);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_CHUNK_CHECKSUM_H_
