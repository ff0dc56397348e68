// The export file reader (client/lib/session_file.h) on arbitrary bytes: it must answer the
// header and batches or DATA_LOSS / NOT_FOUND naming the file, never crash; a file it reads to a
// clean end must hold exactly the transitions its header announces, and written again by
// SessionFileWriter it must read back chunk for chunk.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "client/lib/session_file.h"
#include "tests/fuzz/fuzz_input.h"

namespace dynamem::fuzz {
namespace {

// Reads the whole file: its chunks (the header first), or the first error.
absl::StatusOr<std::vector<v1::SessionChunk>> ReadAll(const std::string& path) {
  absl::StatusOr<std::unique_ptr<SessionFileReader>> reader = SessionFileReader::Open(path);
  if (!reader.ok()) return reader.status();
  std::vector<v1::SessionChunk> chunks(1);
  *chunks[0].mutable_header() = (*reader)->header();
  uint64_t transitions = 0;
  for (;;) {
    v1::SessionChunk chunk;
    absl::StatusOr<bool> next = (*reader)->Next(&chunk);
    if (!next.ok()) return next.status();
    if (!*next) break;
    if (!chunk.has_transitions() && !chunk.has_agent_state_part()) {
      Fail("Next gave a chunk that is neither an agent state part nor transitions");
    }
    transitions += chunk.transitions().transitions_size();
    chunks.push_back(std::move(chunk));
  }
  if (transitions != chunks[0].header().logged_transitions()) {
    Fail("a file read to its end holds another count of transitions than its header's");
  }
  return chunks;
}

void CheckError(const absl::Status& status, const std::string& path) {
  if (!absl::StartsWith(status.message(), path)) Fail("an error that does not name the file");
  if (!absl::IsDataLoss(status) && !absl::IsNotFound(status)) Fail("an error of another code");
}

}  // namespace
}  // namespace dynamem::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace dynamem;
  static const std::string path = "/tmp/session_file_fuzz_" + std::to_string(getpid());
  static const std::string copy = path + ".copy";
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  absl::StatusOr<std::vector<v1::SessionChunk>> chunks = fuzz::ReadAll(path);
  if (!chunks.ok()) {
    fuzz::CheckError(chunks.status(), path);
    return 0;
  }
  {
    absl::StatusOr<std::unique_ptr<SessionFileWriter>> writer = SessionFileWriter::Create(copy);
    if (!writer.ok()) fuzz::Fail("cannot create the copy");
    for (const v1::SessionChunk& chunk : *chunks) {
      if (!(*writer)->Append(chunk).ok()) fuzz::Fail("the writer refuses a chunk the reader took");
    }
    if (!(*writer)->Commit().ok()) fuzz::Fail("the writer refuses a file the reader took");
  }
  absl::StatusOr<std::vector<v1::SessionChunk>> again = fuzz::ReadAll(copy);
  std::remove(copy.c_str());
  if (!again.ok() || again->size() != chunks->size()) fuzz::Fail("the copy does not read back");
  // The checksums are the file's, not the content's (a file of format 1 has none, the writer
  // seals every chunk, the reader joins an agent state's parts into the header): the chunks say
  // the same besides.
  for (size_t i = 0; i < chunks->size(); ++i) {
    v1::SessionChunk read = (*chunks)[i], copied = (*again)[i];
    read.clear_checksum();
    copied.clear_checksum();
    if (copied.SerializeAsString() != read.SerializeAsString()) {
      fuzz::Fail("a chunk of the copy differs");
    }
  }
  return 0;
}
