#include "core/util/checkpoint_codec.h"

#include <cstring>

#include "absl/strings/str_cat.h"

namespace dynamem {
namespace {

uint64_t LoadLittleEndian(absl::string_view bytes) {
  uint64_t value = 0;
  for (size_t i = 0; i < bytes.size(); ++i) {
    value |= static_cast<uint64_t>(static_cast<unsigned char>(bytes[i])) << (8 * i);
  }
  return value;
}

}  // namespace

void CheckpointWriter::PutU32(uint32_t value) {
  for (int i = 0; i < 4; ++i) out_->push_back(static_cast<char>((value >> (8 * i)) & 0xff));
}

void CheckpointWriter::PutU64(uint64_t value) {
  for (int i = 0; i < 8; ++i) out_->push_back(static_cast<char>((value >> (8 * i)) & 0xff));
}

void CheckpointWriter::PutDouble(double value) {
  static_assert(sizeof(double) == sizeof(uint64_t), "doubles must be 64-bit IEEE-754");
  uint64_t bits;
  std::memcpy(&bits, &value, sizeof bits);
  PutU64(bits);
}

void CheckpointWriter::PutDoubles(absl::Span<const double> values) {
  const size_t at = out_->size();
  out_->resize(at + values.size() * sizeof(uint64_t));
  char* bytes = out_->data() + at;
  for (double value : values) {
    uint64_t bits;
    std::memcpy(&bits, &value, sizeof bits);
    for (int i = 0; i < 8; ++i) *bytes++ = static_cast<char>((bits >> (8 * i)) & 0xff);
  }
}

void CheckpointWriter::PutBytes(absl::string_view bytes) {
  PutU64(bytes.size());
  out_->append(bytes.data(), bytes.size());
}

absl::Status CheckpointReader::Take(absl::string_view field, size_t n, absl::string_view* taken) {
  if (rest_.size() < n) {
    return absl::DataLossError(absl::StrCat("checkpoint truncated: ", field, " needs ", n,
                                            " bytes, ", rest_.size(), " left"));
  }
  *taken = rest_.substr(0, n);
  rest_.remove_prefix(n);
  return absl::OkStatus();
}

absl::Status CheckpointReader::ReadU32(absl::string_view field, uint32_t* value) {
  absl::string_view bytes;
  if (absl::Status s = Take(field, 4, &bytes); !s.ok()) return s;
  *value = static_cast<uint32_t>(LoadLittleEndian(bytes));
  return absl::OkStatus();
}

absl::Status CheckpointReader::ReadU64(absl::string_view field, uint64_t* value) {
  absl::string_view bytes;
  if (absl::Status s = Take(field, 8, &bytes); !s.ok()) return s;
  *value = LoadLittleEndian(bytes);
  return absl::OkStatus();
}

absl::Status CheckpointReader::ReadI64(absl::string_view field, int64_t* value) {
  uint64_t bits;
  if (absl::Status s = ReadU64(field, &bits); !s.ok()) return s;
  *value = static_cast<int64_t>(bits);
  return absl::OkStatus();
}

absl::Status CheckpointReader::ReadDouble(absl::string_view field, double* value) {
  uint64_t bits;
  if (absl::Status s = ReadU64(field, &bits); !s.ok()) return s;
  std::memcpy(value, &bits, sizeof bits);
  return absl::OkStatus();
}

absl::Status CheckpointReader::ReadBytes(absl::string_view field, absl::string_view* bytes) {
  const absl::string_view before = rest_;
  uint64_t size;
  if (absl::Status s = ReadU64(field, &size); !s.ok()) return s;
  if (size > rest_.size()) {
    const size_t left = rest_.size();
    rest_ = before;
    return absl::DataLossError(
        absl::StrCat("checkpoint truncated: ", field, " has ", size, " bytes, ", left, " left"));
  }
  *bytes = rest_.substr(0, size);
  rest_.remove_prefix(size);
  return absl::OkStatus();
}

absl::Status CheckpointReader::ExpectEnd(absl::string_view what) const {
  if (rest_.empty()) return absl::OkStatus();
  return absl::DataLossError(
      absl::StrCat("checkpoint corrupt: ", rest_.size(), " unexpected bytes after ", what));
}

uint64_t Fingerprint64(absl::string_view bytes) {
  uint64_t hash = 0xcbf29ce484222325ull;
  for (char c : bytes) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 0x100000001b3ull;
  }
  return hash;
}

}  // namespace dynamem
