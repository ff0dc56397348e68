// The export file: a session as written by Client::Export and read by Client::Import, the
// ExportSession stream stored as is. Layout:
//
//   bytes 0-7    magic "DYNAMEM\0"
//   bytes 8-11   the file format's version, unsigned 32-bit little-endian: 2
//   then         v1::SessionChunk messages, each preceded by its size as a varint (protobuf's
//                length-delimited form) and sealed with its checksum (chunk_checksum.h): first
//                a SessionHeader, then the agent state's parts when the header announces them
//                (agent_state_size), then ClientWatermarkBatches when it announces them
//                (client_count), then TransitionBatches holding header.logged_transitions
//                transitions in all, in memory order;
//   then         the trailer: a byte 0 (an empty message, which no chunk is), the number of
//                chunks and the XXH3-64 of their checksums in order (each 8 bytes
//                little-endian), and the end of file.
// Version 1 is the same without the checksums and the trailer; it is still read.
//
// SessionFileWriter writes "<path>.tmp", fsyncs it and renames it to `path` on Commit, so a
// failed export leaves no partial file; SessionFileReader checks the magic, the version, every
// chunk's checksum, that the header comes first and only once, that the transitions add up to
// header.logged_transitions, and the trailer. Errors name the file (DATA_LOSS for a damaged or
// truncated one). One object per file; not thread-safe.
#ifndef DYNAMEM_CLIENT_LIB_SESSION_FILE_H_
#define DYNAMEM_CLIENT_LIB_SESSION_FILE_H_

#include <cstdint>
#include <fstream>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dynamem/v1/dynamem.pb.h"
#include "google/protobuf/io/zero_copy_stream_impl.h"

namespace dynamem {

inline constexpr uint32_t kSessionFileVersion = 2;

class SessionFileWriter {
 public:
  // PERMISSION_DENIED style error naming the path when it cannot be created.
  static absl::StatusOr<std::unique_ptr<SessionFileWriter>> Create(const std::string& path);
  // Removes the temporary file unless Commit succeeded.
  ~SessionFileWriter();

  // Appends a chunk: the first must be the header.
  absl::Status Append(const v1::SessionChunk& chunk);
  // Checks the transition count against the header, flushes and renames into place.
  absl::Status Commit();
  uint64_t transitions() const { return transitions_; }

 private:
  SessionFileWriter(std::string path, std::string temp_path);

  std::string path_, temp_path_;
  std::ofstream out_;
  bool has_header_ = false;
  uint64_t expected_ = 0;
  uint64_t transitions_ = 0;
  std::string checksums_;  // of the chunks written, 8 bytes each (the trailer's)
  bool committed_ = false;
};

class SessionFileReader {
 public:
  // NOT_FOUND naming the path when it cannot be opened; DATA_LOSS when it is not an export
  // file of a known version or does not begin with a header. The header is then header().
  static absl::StatusOr<std::unique_ptr<SessionFileReader>> Open(const std::string& path);

  const v1::SessionHeader& header() const { return header_; }
  // The next chunk: the agent state's parts and the clients right after the header (when it
  // announces them, agent_state_size and client_count), then the transition batches. True with
  // *chunk filled (its checksum kept), false at a clean end of file (the count and the trailer
  // checked). DATA_LOSS naming the file for a damaged or truncated one, or a chunk out of that
  // order.
  absl::StatusOr<bool> Next(v1::SessionChunk* chunk);

 private:
  explicit SessionFileReader(std::string path);

  // A chunk just parsed: its checksum (version 2), counted for the trailer.
  absl::Status Verify(const v1::SessionChunk& chunk);
  // At the empty message that opens the trailer (version 2): the trailer and the end of file.
  absl::Status ReadTrailer();

  std::string path_;
  std::ifstream in_;
  std::unique_ptr<google::protobuf::io::IstreamInputStream> stream_;
  uint32_t version_ = 0;
  v1::SessionHeader header_;
  uint64_t transitions_ = 0;
  bool in_transitions_ = false;  // a batch was read: no agent state part or clients may follow
  uint64_t chunks_ = 0;
  std::string checksums_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_SESSION_FILE_H_
