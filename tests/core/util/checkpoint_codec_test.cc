#include "core/util/checkpoint_codec.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(CheckpointCodecTest, WritesLittleEndianAndTheBitsOfDoubles) {
  std::string bytes;
  CheckpointWriter writer(&bytes);
  writer.PutU32(0x01020304u);
  writer.PutU64(0x0102030405060708ull);
  writer.PutI64(-2);
  writer.PutDouble(1.0);
  writer.PutBytes("ab");
  EXPECT_EQ(bytes, std::string("\x04\x03\x02\x01"
                               "\x08\x07\x06\x05\x04\x03\x02\x01"
                               "\xfe\xff\xff\xff\xff\xff\xff\xff"
                               "\x00\x00\x00\x00\x00\x00\xf0\x3f"
                               "\x02\x00\x00\x00\x00\x00\x00\x00"
                               "ab",
                               4 + 8 + 8 + 8 + 8 + 2));
}

TEST(CheckpointCodecTest, ReadsBackEveryValueExactly) {
  const double doubles[] = {0.1,
                            -0.0,
                            std::numeric_limits<double>::denorm_min(),
                            std::numeric_limits<double>::max(),
                            -std::numeric_limits<double>::infinity(),
                            std::nan("0x5")};
  std::string bytes;
  CheckpointWriter writer(&bytes);
  writer.PutU32(7);
  writer.PutI64(std::numeric_limits<int64_t>::min());
  for (double d : doubles) writer.PutDouble(d);
  writer.PutBytes(std::string("x\0y", 3));
  CheckpointReader reader(bytes);
  uint32_t u32;
  int64_t i64;
  ASSERT_TRUE(reader.ReadU32("u32", &u32).ok());
  EXPECT_EQ(u32, 7u);
  ASSERT_TRUE(reader.ReadI64("i64", &i64).ok());
  EXPECT_EQ(i64, std::numeric_limits<int64_t>::min());
  for (double d : doubles) {
    double got;
    ASSERT_TRUE(reader.ReadDouble("double", &got).ok());
    EXPECT_EQ(std::memcmp(&got, &d, sizeof d), 0) << d;
  }
  absl::string_view text;
  ASSERT_TRUE(reader.ReadBytes("text", &text).ok());
  EXPECT_EQ(text, absl::string_view("x\0y", 3));
  EXPECT_TRUE(reader.ExpectEnd("the end").ok());
}

TEST(CheckpointCodecTest, ReadsPastTheEndNameTheFieldAndConsumeNothing) {
  std::string bytes;
  CheckpointWriter writer(&bytes);
  writer.PutU32(1);
  writer.PutBytes("abc");
  bytes.pop_back();  // the text's length says 3, 2 bytes follow
  CheckpointReader short_reader(absl::string_view(bytes).substr(0, 3));
  uint32_t u32;
  absl::Status s = short_reader.ReadU32("header.version", &u32);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(s.message().find("header.version"), std::string::npos) << s;
  EXPECT_EQ(short_reader.remaining(), 3u);

  CheckpointReader reader(bytes);
  ASSERT_TRUE(reader.ReadU32("u32", &u32).ok());
  absl::string_view text;
  s = reader.ReadBytes("the text", &text);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(s.message().find("the text"), std::string::npos) << s;
  EXPECT_EQ(reader.remaining(), 8u + 2u);
  EXPECT_EQ(reader.ExpectEnd("the text").code(), absl::StatusCode::kDataLoss);
  uint64_t u64;
  ASSERT_TRUE(reader.ReadU64("the length", &u64).ok());
  EXPECT_EQ(u64, 3u);
}

TEST(CheckpointCodecTest, FingerprintIsFnv1a64) {
  EXPECT_EQ(Fingerprint64(""), 0xcbf29ce484222325ull);
  EXPECT_EQ(Fingerprint64("a"), 0xaf63dc4c8601ec8cull);
  EXPECT_EQ(Fingerprint64("foobar"), 0x85944171f73967e8ull);
}

}  // namespace
}  // namespace dynamem
