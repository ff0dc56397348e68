// The replica mapping (proto/convert/replica.h) against a bitwise CRC-32 written from its
// definition, the standard check value, and values HAProxy 2.6's `crc32` converter gave for
// the same names; and the checks of a replica's place.
#include "proto/convert/replica.h"

#include <random>
#include <string>

#include "gtest/gtest.h"
#include "proto/convert/status_details.h"

namespace dynamem {
namespace {

// CRC-32 (IEEE 802.3), reflected, bit by bit: the reference.
uint32_t BitwiseCrc32(const std::string& bytes) {
  uint32_t crc = 0xffffffffu;
  for (const unsigned char c : bytes) {
    crc ^= c;
    for (int bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

TEST(ReplicaTest, Crc32IsTheStandardOne) {
  EXPECT_EQ(Crc32Of("123456789"), 0xcbf43926u);  // the standard check value
  EXPECT_EQ(Crc32Of(""), 0u);
  std::mt19937 random(17);
  for (int n = 0; n < 1000; ++n) {
    std::string name(1 + random() % 128, ' ');
    for (char& c : name) c = static_cast<char>(0x21 + random() % 94);
    ASSERT_EQ(Crc32Of(name), BitwiseCrc32(name)) << name;
  }
}

TEST(ReplicaTest, OwnersAreThoseHaproxyComputes) {
  // req.fhdr(dynamem-session),crc32 and ...,crc32,mod(3) answered by HAProxy 2.6.
  EXPECT_EQ(Crc32Of("arm"), 2556329620u);
  EXPECT_EQ(OwnerOf("arm", 3), 1u);
  EXPECT_EQ(Crc32Of("robot-1"), 3179477714u);
  EXPECT_EQ(OwnerOf("robot-1", 3), 2u);
  EXPECT_EQ(OwnerOf("a.b_c-9", 3), 2u);
  EXPECT_EQ(OwnerOf("zz", 3), 0u);
  EXPECT_EQ(OwnerOf("anything", 1), 0u);
}

TEST(ReplicaTest, PlaceIsChecked) {
  EXPECT_TRUE(CheckReplicaPlace({}, "count", "index").ok());
  EXPECT_TRUE(CheckReplicaPlace({4, 3}, "count", "index").ok());
  const absl::Status zero = CheckReplicaPlace({0, 0}, "replica.count", "replica.index");
  EXPECT_EQ(FieldOf(zero), "replica.count");
  EXPECT_EQ(CheckReplicaPlace({kMaxReplicas + 1, 0}, "c", "i").code(),
            absl::StatusCode::kInvalidArgument);
  const absl::Status beyond = CheckReplicaPlace({3, 3}, "replica.count", "replica.index");
  EXPECT_EQ(FieldOf(beyond), "replica.index");
  EXPECT_EQ(beyond.message(), "replica.index must be below replica.count (3), got 3");
  // A leaving replica (index == count) is a place only where it is allowed, and owns nothing.
  const absl::Status leaving = CheckReplicaPlace({2, 2}, "replica.count", "replica.index", true);
  EXPECT_TRUE(leaving.ok()) << leaving;
  EXPECT_EQ(CheckReplicaPlace({2, 3}, "replica.count", "replica.index", true).message(),
            "replica.index must be below replica.count or equal to it (2), got 3");
  EXPECT_TRUE((ReplicaPlace{2, 2}.leaving()));
  for (const char* name : {"arm", "robot-1", "zz", "a.b_c-9"}) {
    EXPECT_FALSE((ReplicaPlace{2, 2}.Owns(name))) << name;
  }
  EXPECT_TRUE((ReplicaPlace{3, 1}.Owns("arm")));
  EXPECT_FALSE((ReplicaPlace{3, 0}.Owns("arm")));
}

}  // namespace
}  // namespace dynamem
