// The export file format (client/lib/session_file.h) without a server: a written file reads
// back chunk for chunk; a damaged, truncated or foreign file is DATA_LOSS naming it, and so is
// every one of many random bit flips that changes what it reads; a failed export leaves no file
// behind.
#include "client/lib/session_file.h"

#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/delimited_message_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "proto/convert/chunk_checksum.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

std::string Path(const std::string& name) {
  return absl::StrCat(::testing::TempDir(), "session_file_test_", getpid(), "_", name);
}

v1::SessionChunk Header(uint64_t memory_size) {
  v1::SessionChunk chunk;
  v1::SessionHeader* header = chunk.mutable_header();
  header->set_format_version(1);
  header->set_name("arm");
  header->mutable_options()->add_state()->set_name("theta");
  header->set_agent_state(std::string("\0\1\2opaque", 9));
  header->set_logged_transitions(memory_size);
  return chunk;
}

v1::SessionChunk Transitions(int n, double offset) {
  v1::SessionChunk chunk;
  for (int i = 0; i < n; ++i) {
    v1::Transition* t = chunk.mutable_transitions()->add_transitions();
    t->add_state(offset + i);
    t->set_action(i % 3);
    t->set_reward(-1.0 / (i + 1));
    t->add_next_state(offset + i + 0.5);
  }
  return chunk;
}

std::string WriteExample(const std::string& name) {
  const std::string path = Path(name);
  std::unique_ptr<SessionFileWriter> writer = *SessionFileWriter::Create(path);
  EXPECT_TRUE(writer->Append(Header(5)).ok());
  EXPECT_TRUE(writer->Append(Transitions(3, 0)).ok());
  EXPECT_TRUE(writer->Append(Transitions(2, 10)).ok());
  EXPECT_TRUE(writer->Commit().ok());
  return path;
}

std::string Bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

TEST(ClientSessionFileTest, ReadsBackWhatWasWritten) {
  const std::string path = WriteExample("round_trip");
  EXPECT_THAT(Bytes(path), StartsWith(std::string("DYNAMEM\0\2\0\0\0", 12)));
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  absl::StatusOr<std::unique_ptr<SessionFileReader>> reader = SessionFileReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_TRUE(
      google::protobuf::util::MessageDifferencer::Equals((*reader)->header(), Header(5).header()));
  v1::SessionChunk chunk;
  ASSERT_TRUE(*(*reader)->Next(&chunk));
  v1::SessionChunk expected = Transitions(3, 0);
  SealChunk(&expected);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(chunk, expected));
  ASSERT_TRUE(*(*reader)->Next(&chunk));
  expected = Transitions(2, 10);
  SealChunk(&expected);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(chunk, expected));
  absl::StatusOr<bool> end = (*reader)->Next(&chunk);
  ASSERT_TRUE(end.ok()) << end.status();
  EXPECT_FALSE(*end);
}

// What a reader reads of the file at `path`: every chunk serialized, or the error.
absl::StatusOr<std::string> ReadAll(const std::string& path) {
  absl::StatusOr<std::unique_ptr<SessionFileReader>> reader = SessionFileReader::Open(path);
  if (!reader.ok()) return reader.status();
  std::string read = (*reader)->header().SerializeAsString();
  v1::SessionChunk chunk;
  while (true) {
    absl::StatusOr<bool> more = (*reader)->Next(&chunk);
    if (!more.ok()) return more.status();
    if (!*more) return read;
    read += chunk.transitions().SerializeAsString();
  }
}

TEST(ClientSessionFileTest, AVersion1FileIsStillRead) {
  const std::string path = Path("version1");
  {
    std::ofstream out(path, std::ios::binary);
    out.write("DYNAMEM\0\1\0\0\0", 12);
    for (const v1::SessionChunk& chunk : {Header(3), Transitions(3, 0)}) {
      ASSERT_TRUE(google::protobuf::util::SerializeDelimitedToOstream(chunk, &out));
    }
  }
  absl::StatusOr<std::string> read = ReadAll(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(*read, Header(3).header().SerializeAsString() +
                       Transitions(3, 0).transitions().SerializeAsString());
}

// Seeded single-bit flips anywhere in an export file: each one is refused (DATA_LOSS naming
// the file) or reads exactly as the original does.
TEST(ClientSessionFileTest, RandomBitFlipsAreDataLossOrHarmless) {
  const std::string path = Path("flips_original");
  {
    std::unique_ptr<SessionFileWriter> writer = *SessionFileWriter::Create(path);
    ASSERT_TRUE(writer->Append(Header(60)).ok());
    for (int batch = 0; batch < 4; ++batch) {
      ASSERT_TRUE(writer->Append(Transitions(15, batch * 100)).ok());
    }
    ASSERT_TRUE(writer->Commit().ok());
  }
  const std::string original = Bytes(path);
  const absl::StatusOr<std::string> reference = ReadAll(path);
  ASSERT_TRUE(reference.ok()) << reference.status();
  std::mt19937_64 random(15);
  const std::string flipped_path = Path("flipped");
  int detected = 0, harmless = 0;
  for (int flip = 0; flip < 400; ++flip) {
    std::string bytes = original;
    const size_t byte = std::uniform_int_distribution<size_t>(0, bytes.size() - 1)(random);
    const int bit = std::uniform_int_distribution<int>(0, 7)(random);
    bytes[byte] = static_cast<char>(bytes[byte] ^ (1 << bit));
    { std::ofstream(flipped_path, std::ios::binary | std::ios::trunc) << bytes; }
    const absl::StatusOr<std::string> read = ReadAll(flipped_path);
    if (!read.ok()) {
      EXPECT_TRUE(absl::IsDataLoss(read.status()))
          << "byte " << byte << " bit " << bit << ": " << read.status();
      EXPECT_THAT(std::string(read.status().message()), StartsWith(flipped_path + ": "));
      ++detected;
    } else {
      EXPECT_EQ(*read, *reference) << "byte " << byte << " bit " << bit << " read silently";
      ++harmless;
    }
  }
  std::cout << "export file: 400 flips (seed 15): " << detected << " detected, " << harmless
            << " harmless" << std::endl;
}

TEST(ClientSessionFileTest, DamageIsDataLossNamingTheFile) {
  const std::string bytes = Bytes(WriteExample("original"));
  const auto read_all = [](const std::string& path) -> absl::Status {
    absl::StatusOr<std::unique_ptr<SessionFileReader>> reader = SessionFileReader::Open(path);
    if (!reader.ok()) return reader.status();
    v1::SessionChunk chunk;
    while (true) {
      absl::StatusOr<bool> more = (*reader)->Next(&chunk);
      if (!more.ok()) return more.status();
      if (!*more) return absl::OkStatus();
    }
  };
  const auto write = [](const std::string& name, const std::string& text) {
    const std::string path = Path(name);
    std::ofstream(path, std::ios::binary) << text;
    return path;
  };
  const std::string cut = write("cut", bytes.substr(0, bytes.size() - 3));
  v1::SessionChunk last = Transitions(2, 10);
  SealChunk(&last);
  constexpr size_t kTrailer = 17;
  const std::string short_by_a_batch =
      write("short", bytes.substr(0, bytes.size() - kTrailer - last.ByteSizeLong() - 1));
  std::string changed = bytes;
  // In the last batch's last value, before the chunk's checksum field (9 bytes).
  changed[bytes.size() - kTrailer - 9 - 3] ^= 0x10;
  const std::string damaged = write("damaged", changed);
  const std::string foreign = write("foreign", "PK\3\4 a zip file");
  std::string versioned = bytes;
  versioned[8] = 3;
  const std::string future = write("future", versioned);
  for (const std::string& path : {cut, short_by_a_batch, foreign, future, damaged}) {
    const absl::Status status = read_all(path);
    EXPECT_TRUE(absl::IsDataLoss(status)) << path << ": " << status;
    EXPECT_THAT(std::string(status.message()), StartsWith(path + ": "));
  }
  EXPECT_THAT(std::string(read_all(short_by_a_batch).message()),
              HasSubstr("truncated: it ends after 3 transitions"));
  EXPECT_THAT(std::string(read_all(future).message()), HasSubstr("version 3"));
  EXPECT_THAT(std::string(read_all(damaged).message()), HasSubstr("chunk 2: checksum"));
  EXPECT_TRUE(absl::IsNotFound(read_all(Path("missing"))));
}

TEST(ClientSessionFileTest, AnIncompleteExportLeavesNoFile) {
  const std::string path = Path("incomplete");
  {
    std::unique_ptr<SessionFileWriter> writer = *SessionFileWriter::Create(path);
    EXPECT_TRUE(absl::IsDataLoss(writer->Append(Transitions(1, 0))));  // no header yet
    ASSERT_TRUE(writer->Append(Header(4)).ok());
    ASSERT_TRUE(writer->Append(Transitions(3, 0)).ok());
    const absl::Status commit = writer->Commit();
    EXPECT_TRUE(absl::IsDataLoss(commit)) << commit;
    EXPECT_THAT(std::string(commit.message()),
                HasSubstr("held 3 transitions, its header announced 4"));
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
}

}  // namespace
}  // namespace dynamem
