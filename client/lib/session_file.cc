#include "client/lib/session_file.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <utility>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/delimited_message_util.h"

namespace dynamem {
namespace {

constexpr char kMagic[8] = {'D', 'Y', 'N', 'A', 'M', 'E', 'M', '\0'};

void PutVersion(uint32_t version, char out[4]) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((version >> (8 * i)) & 0xff);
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
  if (!google::protobuf::util::SerializeDelimitedToOstream(chunk, &out_)) {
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
  out_.flush();
  out_.close();
  if (!out_) {
    return absl::DataLossError(absl::StrCat(path_, ": cannot write ", temp_path_, " (disk full?)"));
  }
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    return absl::PermissionDeniedError(
        absl::StrCat(path_, ": cannot rename ", temp_path_, " into place: ", std::strerror(errno)));
  }
  committed_ = true;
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
  if (GetVersion(version) != kSessionFileVersion) {
    return absl::DataLossError(absl::StrCat(path, ": export file version ", GetVersion(version),
                                            ", this client reads version ", kSessionFileVersion));
  }
  reader->stream_ = std::make_unique<google::protobuf::io::IstreamInputStream>(&reader->in_);
  v1::SessionChunk first;
  bool clean_eof = false;
  if (!google::protobuf::util::ParseDelimitedFromZeroCopyStream(&first, reader->stream_.get(),
                                                                &clean_eof) ||
      !first.has_header()) {
    return absl::DataLossError(absl::StrCat(path, ": no session header after the magic"));
  }
  reader->header_ = std::move(*first.mutable_header());
  return reader;
}

absl::StatusOr<bool> SessionFileReader::Next(v1::SessionChunk* chunk) {
  chunk->Clear();  // parsing merges into the message
  bool clean_eof = false;
  if (!google::protobuf::util::ParseDelimitedFromZeroCopyStream(chunk, stream_.get(), &clean_eof)) {
    if (!clean_eof) {
      return absl::DataLossError(absl::StrCat(path_, ": damaged after ", transitions_,
                                              " transitions (a chunk does not parse)"));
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
  transitions_ += chunk->transitions().transitions_size();
  if (transitions_ > header_.logged_transitions()) {
    return absl::DataLossError(absl::StrCat(path_, ": more transitions than its header announces (",
                                            header_.logged_transitions(), ")"));
  }
  return true;
}

}  // namespace dynamem
