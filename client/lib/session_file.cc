#include "client/lib/session_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <utility>

#include "absl/strings/str_cat.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/util/delimited_message_util.h"
#include "proto/convert/chunk_checksum.h"
#include "xxhash.h"

namespace dynamem {
namespace {

constexpr char kMagic[8] = {'D', 'Y', 'N', 'A', 'M', 'E', 'M', '\0'};

void PutVersion(uint32_t version, char out[4]) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((version >> (8 * i)) & 0xff);
}

void PutLittleEndian64(uint64_t value, std::string* out) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((value >> (8 * i)) & 0xff));
}

// fsync of `path` (a file or a folder).
bool Sync(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool synced = ::fsync(fd) == 0;
  return ::close(fd) == 0 && synced;
}

uint32_t GetVersion(const char in[4]) {
  uint32_t version = 0;
  for (int i = 0; i < 4; ++i)
    version |= static_cast<uint32_t>(static_cast<uint8_t>(in[i])) << (8 * i);
  return version;
}

}  // namespace

SessionFileWriter::SessionFileWriter(std::string path, std::string temp_path)
    : path_(std::move(path)), temp_path_(std::move(temp_path)) {}

absl::StatusOr<std::unique_ptr<SessionFileWriter>> SessionFileWriter::Create(
    const std::string& path) {
  std::unique_ptr<SessionFileWriter> writer(new SessionFileWriter(path, path + ".tmp"));
  writer->out_.open(writer->temp_path_, std::ios::binary | std::ios::trunc);
  if (!writer->out_) {
    return absl::PermissionDeniedError(
        absl::StrCat(path, ": cannot create ", writer->temp_path_, ": ", std::strerror(errno)));
  }
  char version[4];
  PutVersion(kSessionFileVersion, version);
  writer->out_.write(kMagic, sizeof(kMagic));
  writer->out_.write(version, sizeof(version));
  return writer;
}

SessionFileWriter::~SessionFileWriter() {
  if (committed_) return;
  out_.close();
  std::remove(temp_path_.c_str());
}

absl::Status SessionFileWriter::Append(const v1::SessionChunk& chunk) {
  if (chunk.has_header() == has_header_) {
    return absl::DataLossError(
        absl::StrCat(path_, ": the export stream ",
                     has_header_ ? "sent a second header" : "began without a header"));
  }
  if (chunk.has_header()) {
    has_header_ = true;
    expected_ = chunk.header().logged_transitions();
  } else {
    transitions_ += chunk.transitions().transitions_size();
  }
  // A chunk the daemon sealed is checked: damage on the way is not written down as whole.
  if (absl::Status s = CheckChunk(chunk, "checksum"); !s.ok()) {
    return absl::DataLossError(absl::StrCat(path_, ": the export stream's chunk ",
                                            checksums_.size() / 8, ": ", s.message()));
  }
  v1::SessionChunk sealed = chunk;
  SealChunk(&sealed);
  PutLittleEndian64(sealed.checksum(), &checksums_);
  if (!google::protobuf::util::SerializeDelimitedToOstream(sealed, &out_)) {
    return absl::DataLossError(absl::StrCat(path_, ": cannot write ", temp_path_));
  }
  return absl::OkStatus();
}

absl::Status SessionFileWriter::Commit() {
  if (!has_header_)
    return absl::DataLossError(absl::StrCat(path_, ": the export stream was empty"));
  if (transitions_ != expected_) {
    return absl::DataLossError(absl::StrCat(path_, ": the export stream held ", transitions_,
                                            " transitions, its header announced ", expected_));
  }
  std::string trailer(1, '\0');
  PutLittleEndian64(checksums_.size() / 8, &trailer);
  PutLittleEndian64(XXH3_64bits(checksums_.data(), checksums_.size()), &trailer);
  out_.write(trailer.data(), static_cast<std::streamsize>(trailer.size()));
  out_.flush();
  out_.close();
  if (!out_ || !Sync(temp_path_)) {
    return absl::DataLossError(absl::StrCat(path_, ": cannot write ", temp_path_, " (disk full?)"));
  }
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    return absl::PermissionDeniedError(
        absl::StrCat(path_, ": cannot rename ", temp_path_, " into place: ", std::strerror(errno)));
  }
  committed_ = true;
  // The rename itself, so that a power loss keeps the file under its name.
  const std::filesystem::path folder = std::filesystem::path(path_).parent_path();
  if (!Sync(folder.empty() ? "." : folder.string())) {
    return absl::DataLossError(
        absl::StrCat(path_, ": cannot sync its folder: ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

SessionFileReader::SessionFileReader(std::string path) : path_(std::move(path)) {}

absl::StatusOr<std::unique_ptr<SessionFileReader>> SessionFileReader::Open(
    const std::string& path) {
  std::unique_ptr<SessionFileReader> reader(new SessionFileReader(path));
  reader->in_.open(path, std::ios::binary);
  if (!reader->in_) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  char magic[sizeof(kMagic)], version[4];
  reader->in_.read(magic, sizeof(magic));
  reader->in_.read(version, sizeof(version));
  if (!reader->in_ || std::memcmp(magic, kMagic, sizeof(kMagic)) != 0) {
    return absl::DataLossError(
        absl::StrCat(path, ": not a dynamem export file (no DYNAMEM magic at its start)"));
  }
  reader->version_ = GetVersion(version);
  if (reader->version_ != 1 && reader->version_ != kSessionFileVersion) {
    return absl::DataLossError(absl::StrCat(path, ": export file version ", reader->version_,
                                            ", this client reads versions 1 to ",
                                            kSessionFileVersion));
  }
  reader->stream_ = std::make_unique<google::protobuf::io::IstreamInputStream>(&reader->in_);
  v1::SessionChunk first;
  bool clean_eof = false;
  if (!google::protobuf::util::ParseDelimitedFromZeroCopyStream(&first, reader->stream_.get(),
                                                                &clean_eof) ||
      !first.has_header()) {
    return absl::DataLossError(absl::StrCat(path, ": no session header after the magic"));
  }
  if (absl::Status s = reader->Verify(first); !s.ok()) return s;
  reader->header_ = std::move(*first.mutable_header());
  return reader;
}

absl::Status SessionFileReader::Verify(const v1::SessionChunk& chunk) {
  if (version_ == 1) return absl::OkStatus();
  const uint64_t index = chunks_++;
  if (chunk.checksum() == 0) {
    return absl::DataLossError(
        absl::StrCat(path_, ": damaged: chunk ", index, " carries no checksum"));
  }
  if (absl::Status s = CheckChunk(chunk, "checksum"); !s.ok()) {
    return absl::DataLossError(absl::StrCat(path_, ": damaged: chunk ", index, ": ", s.message()));
  }
  PutLittleEndian64(chunk.checksum(), &checksums_);
  return absl::OkStatus();
}

absl::Status SessionFileReader::ReadTrailer() {
  google::protobuf::io::CodedInputStream coded(stream_.get());
  uint64_t count = 0, digest = 0;
  if (!coded.ReadLittleEndian64(&count) || !coded.ReadLittleEndian64(&digest)) {
    return absl::DataLossError(absl::StrCat(path_, ": truncated in its trailer"));
  }
  if (count != chunks_ || digest != XXH3_64bits(checksums_.data(), checksums_.size())) {
    return absl::DataLossError(absl::StrCat(path_, ": damaged: its trailer announces ", count,
                                            " chunks and a checksum over them that the ", chunks_,
                                            " chunks read do not give"));
  }
  char extra;
  if (coded.ReadRaw(&extra, 1)) {
    return absl::DataLossError(absl::StrCat(path_, ": damaged: bytes after its trailer"));
  }
  return absl::OkStatus();
}

absl::StatusOr<bool> SessionFileReader::Next(v1::SessionChunk* chunk) {
  chunk->Clear();  // parsing merges into the message
  bool clean_eof = false;
  const bool parsed =
      google::protobuf::util::ParseDelimitedFromZeroCopyStream(chunk, stream_.get(), &clean_eof);
  const bool trailer = parsed && version_ != 1 && chunk->ByteSizeLong() == 0;
  if (!parsed || trailer) {
    if (!parsed && !clean_eof) {
      return absl::DataLossError(absl::StrCat(path_, ": damaged after ", transitions_,
                                              " transitions (a chunk does not parse)"));
    }
    if (version_ != 1 && !trailer) {
      return absl::DataLossError(absl::StrCat(path_, ": truncated: it ends after ", transitions_,
                                              " transitions without its trailer"));
    }
    if (trailer) {
      if (absl::Status s = ReadTrailer(); !s.ok()) return s;
    }
    if (transitions_ != header_.logged_transitions()) {
      return absl::DataLossError(absl::StrCat(path_, ": truncated: ", transitions_,
                                              " transitions, its header announces ",
                                              header_.logged_transitions()));
    }
    return false;
  }
  if (chunk->has_header()) {
    return absl::DataLossError(
        absl::StrCat(path_, ": a second header after ", transitions_, " transitions"));
  }
  // The agent state's parts and the clients come right after the header, then the transitions.
  if (!chunk->has_transitions() &&
      !((chunk->has_agent_state_part() || chunk->has_clients()) && !in_transitions_)) {
    return absl::DataLossError(absl::StrCat(path_, ": a chunk after ", transitions_,
                                            " transitions is neither transitions nor a part of "
                                            "the agent state or the clients before them"));
  }
  in_transitions_ = in_transitions_ || chunk->has_transitions();
  if (absl::Status s = Verify(*chunk); !s.ok()) return s;
  transitions_ += chunk->transitions().transitions_size();
  if (transitions_ > header_.logged_transitions()) {
    return absl::DataLossError(absl::StrCat(path_, ": more transitions than its header announces (",
                                            header_.logged_transitions(), ")"));
  }
  return true;
}

}  // namespace dynamem
