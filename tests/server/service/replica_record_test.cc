// The replica record beside a database (server/service/replica_record.h) on real files: what is
// saved loads back, a damaged file is DATA_LOSS naming it, and the place a daemon starts in
// follows the precedence rule (the record under unchanged flags, the flags otherwise, which
// remove the record).
#include "server/service/replica_record.h"

#include <filesystem>
#include <fstream>
#include <string>

#include "gtest/gtest.h"
#include "tests/testing/test_dir.h"

namespace dynamem::server {
namespace {

bool operator==(const ReplicaPlace& a, const ReplicaPlace& b) {
  return a.count == b.count && a.index == b.index;
}

class ReplicaRecordTest : public ::testing::Test {
 protected:
  void SetUp() override { db_ = testing::TestDir("replica_record") + "/dynamem.db"; }
  void Write(const std::string& text) { std::ofstream(db_ + ".replica") << text; }
  std::string db_;
};

TEST_F(ReplicaRecordTest, WhatIsSavedLoadsBack) {
  absl::StatusOr<std::optional<ReplicaRecord>> none = LoadReplicaRecord(db_);
  ASSERT_TRUE(none.ok()) << none.status();
  EXPECT_FALSE(none->has_value());
  ASSERT_TRUE(SaveReplicaRecord(db_, {{4, 4}, {3, 2}}).ok());
  absl::StatusOr<std::optional<ReplicaRecord>> loaded = LoadReplicaRecord(db_);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_TRUE(loaded->has_value());
  EXPECT_TRUE(((*loaded)->place == ReplicaPlace{4, 4}));
  EXPECT_TRUE(((*loaded)->flags == ReplicaPlace{3, 2}));
  EXPECT_FALSE(std::filesystem::exists(db_ + ".replica.tmp"));
}

TEST_F(ReplicaRecordTest, ADamagedRecordIsDataLossNamingTheFile) {
  for (const std::string text :
       {"dynamem-replica 1\nplace 2 0\n", "dynamem-replica 2\nplace 2 0\nflags 1 0\n",
        "dynamem-replica 1\nplace 2 3\nflags 1 0\n", "dynamem-replica 1\nplace 2 0\nflags 1 1\n",
        "dynamem-replica 1\nplace two 0\nflags 1 0\n", ""}) {
    Write(text);
    absl::StatusOr<std::optional<ReplicaRecord>> loaded = LoadReplicaRecord(db_);
    EXPECT_EQ(loaded.status().code(), absl::StatusCode::kDataLoss) << text;
    EXPECT_NE(loaded.status().message().find(db_ + ".replica"), std::string::npos);
    EXPECT_EQ(StartingPlace(db_, {1, 0}).status().code(), absl::StatusCode::kDataLoss) << text;
  }
}

TEST_F(ReplicaRecordTest, TheRecordHoldsUnderTheFlagsItWasSetUnder) {
  absl::StatusOr<ReplicaPlace> alone = StartingPlace(db_, {3, 1});
  ASSERT_TRUE(alone.ok()) << alone.status();
  EXPECT_TRUE((*alone == ReplicaPlace{3, 1}));

  ASSERT_TRUE(SaveReplicaRecord(db_, {{4, 1}, {3, 1}}).ok());
  absl::StatusOr<ReplicaPlace> kept = StartingPlace(db_, {3, 1});
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_TRUE((*kept == ReplicaPlace{4, 1}));
  EXPECT_TRUE(std::filesystem::exists(db_ + ".replica"));

  absl::StatusOr<ReplicaPlace> changed = StartingPlace(db_, {4, 1});
  ASSERT_TRUE(changed.ok()) << changed.status();
  EXPECT_TRUE((*changed == ReplicaPlace{4, 1}));
  EXPECT_FALSE(std::filesystem::exists(db_ + ".replica"));
  // The old flags again: the record is gone, they hold.
  absl::StatusOr<ReplicaPlace> back = StartingPlace(db_, {3, 1});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE((*back == ReplicaPlace{3, 1}));
}

}  // namespace
}  // namespace dynamem::server
