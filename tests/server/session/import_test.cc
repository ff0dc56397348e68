// ImportSession's stream over a real Store, in process: the transitions are staged in the
// database as they arrive and what a failed, dropped or crashed import staged is gone (at the
// stream's end, at the store's next open); the watermarks of many clients travel in chunks of
// their own both ways; and an import of a compacted export keeps what the compacted rows left in
// the memory (repeats, reward range), as a restart of the exported session does.

#include <algorithm>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/admin.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/status_details.h"
#include "proto/convert/transitions.h"
#include "server/service/session_stream.h"
#include "server/session/session.h"
#include "server/session/session_manager.h"
#include "server/store/store.h"
#include "tests/testing/manager_test.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/sqlite_query.h"
#include "tests/testing/test_dir.h"

namespace dynamem::server {
namespace {

using ::dynamem::testing::PendulumSession;
using ::dynamem::testing::PendulumTransitions;
using ::testing::HasSubstr;

class ImportTest : public dynamem::testing::ManagerTest {
 protected:
  ImportTest() : ManagerTest("import_test") {}
  void SetUp() override { Open(); }

  int64_t Staged() {
    return ::dynamem::testing::QueryInt(db(), "SELECT count(*) FROM import_staging");
  }

  // Every chunk of the export of session `name`.
  std::vector<v1::SessionChunk> Export(const std::string& name) {
    std::vector<v1::SessionChunk> chunks;
    absl::StatusOr<std::unique_ptr<ExportStream>> stream =
        ExportStream::Begin(*manager_, SessionRef::Named(name));
    EXPECT_TRUE(stream.ok()) << stream.status();
    if (!stream.ok()) return chunks;
    while (true) {
      v1::SessionChunk chunk;
      absl::StatusOr<bool> more = (*stream)->Next(&chunk);
      EXPECT_TRUE(more.ok()) << more.status();
      if (!more.ok() || !*more) return chunks;
      chunks.push_back(std::move(chunk));
    }
  }
  // `chunks` imported as session `name`.
  absl::StatusOr<std::shared_ptr<Session>> Import(std::vector<v1::SessionChunk> chunks,
                                                  const std::string& name) {
    ImportStream stream(manager_.get());
    chunks.front().mutable_header()->set_name(name);
    for (v1::SessionChunk& chunk : chunks) {
      if (absl::Status s = stream.Add(std::move(chunk)); !s.ok()) return s;
    }
    return stream.Finish();
  }
};

v1::SessionChunk HeaderChunk(const std::string& name, uint64_t transitions,
                             uint64_t client_count = 0) {
  v1::SessionChunk chunk;
  v1::SessionHeader* header = chunk.mutable_header();
  header->set_format_version(1);
  header->set_name(name);
  *header->mutable_options() = PendulumSession(v1::ALGORITHM_NONE);
  header->set_logged_transitions(transitions);
  header->set_client_count(client_count);
  return chunk;
}

v1::SessionChunk TransitionsChunk(int n, uint64_t seed) {
  v1::SessionChunk chunk;
  for (v1::Transition& t : PendulumTransitions(n, seed)) {
    *chunk.mutable_transitions()->add_transitions() = std::move(t);
  }
  return chunk;
}

// Clients "robot-<first>" ... of watermark i + 1 each.
v1::SessionChunk ClientsChunk(int first, int n) {
  v1::SessionChunk chunk;
  for (int i = first; i < first + n; ++i) {
    v1::ClientWatermark* mark = chunk.mutable_clients()->add_clients();
    mark->set_client_id(absl::StrCat("robot-", i));
    mark->set_ingest_sequence(i + 1);
  }
  return chunk;
}

// The transitions arrive in the staging table as they come, not in the daemon's memory; an
// import refused part way, one dropped before its end, and one whose process died leave no
// staged row and no session.
TEST_F(ImportTest, AnImportStagesItsRowsAndAFailedOrDroppedOneLeavesNothing) {
  {
    ImportStream stream(manager_.get());
    ASSERT_TRUE(stream.Add(HeaderChunk("refused", 1000)).ok());
    for (int i = 0; i < 3; ++i) ASSERT_TRUE(stream.Add(TransitionsChunk(100, 5 + i)).ok());
    EXPECT_EQ(Staged(), 300);
    v1::SessionChunk bad = TransitionsChunk(10, 9);
    bad.mutable_transitions()->mutable_transitions(4)->set_action(7);
    EXPECT_TRUE(absl::IsInvalidArgument(stream.Add(std::move(bad))));
  }
  EXPECT_EQ(Staged(), 0);
  {
    ImportStream stream(manager_.get());
    ASSERT_TRUE(stream.Add(HeaderChunk("short", 1000)).ok());
    ASSERT_TRUE(stream.Add(TransitionsChunk(200, 3)).ok());
    const absl::Status short_stream = stream.Finish().status();
    EXPECT_THAT(short_stream.message(), HasSubstr("header.logged_transitions is 1000"));
  }
  EXPECT_EQ(Staged(), 0);
  // A crash mid-import: the rows staged by a store that never dropped them.
  const int64_t staging = store_->BeginStaging();
  ASSERT_TRUE(
      store_->Stage(staging, 0, FromProto(TransitionsChunk(50, 4).transitions().transitions()))
          .ok());
  Close();
  EXPECT_EQ(Staged(), 50);
  Open();
  EXPECT_EQ(Staged(), 0);
  EXPECT_TRUE(manager_->List().empty());

  // One that completes takes its rows into the session's log.
  std::vector<v1::SessionChunk> chunks = {HeaderChunk("whole", 300), TransitionsChunk(200, 3),
                                          TransitionsChunk(100, 4)};
  absl::StatusOr<std::shared_ptr<Session>> whole = Import(chunks, "whole");
  ASSERT_TRUE(whole.ok()) << whole.status();
  EXPECT_EQ(Staged(), 0);
  EXPECT_EQ(
      ::dynamem::testing::QueryInt(
          db(), absl::StrCat("SELECT count(*) FROM transitions WHERE session = ", (*whole)->id())),
      300);
  EXPECT_EQ((*whole)->Stats().logged_transitions, 300u);
}

// 10,000 clients: their watermarks travel in chunks of at most 4096 after the header, which
// announces their count, and come back the same from an import of that export; a few clients
// stay in the header as before.
TEST_F(ImportTest, ManyClientsTravelInChunksOfTheirOwn) {
  constexpr int kClients = 10000;
  std::vector<v1::SessionChunk> chunks = {HeaderChunk("fleet", 20, kClients)};
  for (int first = 0; first < kClients; first += 4096) {
    chunks.push_back(ClientsChunk(first, std::min(4096, kClients - first)));
  }
  chunks.push_back(TransitionsChunk(20, 3));
  absl::StatusOr<std::shared_ptr<Session>> fleet = Import(chunks, "fleet");
  ASSERT_TRUE(fleet.ok()) << fleet.status();

  const std::vector<v1::SessionChunk> exported = Export("fleet");
  ASSERT_FALSE(exported.empty());
  EXPECT_EQ(exported[0].header().client_count(), static_cast<uint64_t>(kClients));
  EXPECT_EQ(exported[0].header().clients_size(), 0);
  std::vector<std::string> ids;
  size_t batches = 0;
  for (size_t i = 1; i < exported.size(); ++i) {
    if (!exported[i].has_clients()) {
      EXPECT_TRUE(exported[i].has_transitions()) << "chunk " << i;
      continue;
    }
    EXPECT_EQ(batches + 1, i) << "the clients come before the transitions";
    ++batches;
    EXPECT_LE(exported[i].clients().clients_size(), 4096);
    EXPECT_LT(exported[i].ByteSizeLong(), size_t{1} << 20);
    for (const v1::ClientWatermark& mark : exported[i].clients().clients()) {
      ids.push_back(absl::StrCat(mark.client_id(), "=", mark.ingest_sequence()));
    }
  }
  EXPECT_EQ(batches, 3u);
  ASSERT_EQ(ids.size(), static_cast<size_t>(kClients));
  std::vector<std::string> expected;
  for (int i = 0; i < kClients; ++i) expected.push_back(absl::StrCat("robot-", i, "=", i + 1));
  std::sort(expected.begin(), expected.end());
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(ids, expected);

  absl::StatusOr<std::shared_ptr<Session>> copy = Import(exported, "copy");
  ASSERT_TRUE(copy.ok()) << copy.status();
  std::vector<v1::SessionChunk> again = Export("copy");
  for (size_t i = 1; i < exported.size(); ++i) {
    EXPECT_EQ(again[i].SerializeAsString(), exported[i].SerializeAsString()) << "chunk " << i;
  }

  // Out of order, or more than announced: refused, naming the field.
  ImportStream stream(manager_.get());
  ASSERT_TRUE(stream.Add(HeaderChunk("bad", 20, 10)).ok());
  EXPECT_THAT(stream.Add(TransitionsChunk(20, 3)).message(), HasSubstr("header.client_count"));
  ImportStream over(manager_.get());
  ASSERT_TRUE(over.Add(HeaderChunk("bad", 20, 10)).ok());
  EXPECT_EQ(FieldOf(over.Add(ClientsChunk(0, 11))), "clients");
  ImportStream both(manager_.get());
  v1::SessionChunk header = HeaderChunk("bad", 20, 10);
  *header.mutable_header()->add_clients() = ClientsChunk(0, 1).clients().clients(0);
  EXPECT_EQ(FieldOf(both.Add(std::move(header))), "header.client_count");

  // A session with few clients exports them in its header.
  ASSERT_TRUE(Import({HeaderChunk("few", 0, 3), ClientsChunk(0, 3)}, "few").ok());
  const std::vector<v1::SessionChunk> few = Export("few");
  EXPECT_EQ(few[0].header().clients_size(), 3);
  EXPECT_EQ(few[0].header().client_count(), 0u);
  EXPECT_EQ(few.size(), 1u);
}

// Session "capped": 3,000 transitions into a memory of capacity 100, checkpointed (compacted)
// every 500, a tenth repeating one learned 40 back and the first two with rewards no later one
// has; chunks_ is its export.
class CompactedExportTest : public ImportTest {
 protected:
  void SetUp() override {
    ImportTest::SetUp();
    if (HasFatalFailure()) return;
    v1::CreateSessionRequest create;
    create.set_name("capped");
    *create.mutable_options() = PendulumSession(v1::ALGORITHM_DYNA);
    create.mutable_options()->mutable_model()->set_capacity(100);
    absl::StatusOr<std::shared_ptr<Session>> created = manager_->Create(FromProto(create));
    ASSERT_TRUE(created.ok()) << created.status();
    capped_ = *created;
    std::vector<v1::Transition> all = PendulumTransitions(3000, 11);
    all[0].set_reward(-1000);
    all[1].set_reward(500);
    for (int i = 40; i < 3000; ++i) {
      if (i % 10 == 3) all[i] = all[i - 40];
    }
    for (int first = 0; first < 3000; first += 500) {
      std::vector<Transition> batch;
      for (int i = first; i < first + 500; ++i) batch.push_back(FromProto(all[i]));
      absl::Notification durable;
      absl::Status committed;
      ASSERT_TRUE(capped_
                      ->Ingest("i:logger", first / 500 + 1, std::move(batch),
                               [&](absl::Status s, uint64_t) {
                                 committed = s;
                                 durable.Notify();
                               })
                      .ok());
      durable.WaitForNotification();
      ASSERT_TRUE(committed.ok()) << committed;
      ASSERT_TRUE(manager_->CheckpointAll().ok());
    }
    absl::StatusOr<LogStart> start = store_->GetLogStart(capped_->id());
    ASSERT_TRUE(start.ok()) << start.status();
    ASSERT_GT(start->index, 2000) << "the log was not compacted";
    start_ = *start;
    repeats_ = capped_->Stats().repeats;
    ASSERT_GT(repeats_, 150u);
    chunks_ = Export("capped");
  }
  void TearDown() override {
    capped_.reset();
    ImportTest::TearDown();
  }

  // `copy` counts the repeats of "capped", holds its memory, and keeps its log start's repeats
  // and reward range with its log from 0.
  void ExpectAsExported(Session& copy) {
    EXPECT_EQ(copy.Stats().repeats, repeats_);
    EXPECT_EQ(copy.MemorySamples(), capped_->MemorySamples());
    absl::StatusOr<LogStart> copied = store_->GetLogStart(copy.id());
    ASSERT_TRUE(copied.ok()) << copied.status();
    EXPECT_EQ(copied->index, 0);
    EXPECT_EQ(copied->repeats, start_.repeats);
    EXPECT_EQ(copied->reward_min, -1000);
    EXPECT_EQ(copied->reward_max, 500);
    ASSERT_EQ(copied->repeated.size(), start_.repeated.size());
    for (size_t i = 0; i < copied->repeated.size(); ++i) {
      EXPECT_EQ(copied->repeated[i], start_.repeated[i] - start_.index);
    }
  }

  std::shared_ptr<Session> capped_;
  LogStart start_;
  uint64_t repeats_ = 0;
  std::vector<v1::SessionChunk> chunks_;
};

// The export holds the live window only, and its header what the compaction took away.
TEST_F(CompactedExportTest, ItsHeaderHoldsTheRepeatsAndRewardRangeCompactedAway) {
  const v1::SessionHeader& header = chunks_[0].header();
  EXPECT_EQ(header.logged_transitions(), static_cast<uint64_t>(3000 - start_.index));
  EXPECT_EQ(header.compacted_reward_min(), -1000);
  EXPECT_EQ(header.compacted_reward_max(), 500);
  EXPECT_EQ(header.compacted_repeats(), static_cast<uint64_t>(start_.repeats));
}

// Its import counts the repeats and keeps the reward range of the rows compacted away, as the
// exported session and its restart do.
TEST_F(CompactedExportTest, AnImportOfItKeepsItsRepeatsAndRewardRange) {
  const v1::SessionHeader& header = chunks_[0].header();
  absl::StatusOr<std::shared_ptr<Session>> copy = Import(chunks_, "copy");
  ASSERT_TRUE(copy.ok()) << copy.status();
  ExpectAsExported(**copy);
  const std::vector<v1::SessionChunk> again = Export("copy");
  EXPECT_EQ(again[0].header().compacted_repeats(), header.compacted_repeats());
  EXPECT_EQ(again[0].header().compacted_reward_min(), -1000);
  EXPECT_EQ(again[0].header().repeated_transitions_size(), header.repeated_transitions_size());

  copy->reset();
  capped_.reset();
  Close();
  Open();
  absl::StatusOr<std::shared_ptr<Session>> restarted = manager_->Find(SessionRef::Named("copy"));
  ASSERT_TRUE(restarted.ok()) << restarted.status();
  absl::StatusOr<std::shared_ptr<Session>> capped = manager_->Find(SessionRef::Named("capped"));
  ASSERT_TRUE(capped.ok()) << capped.status();
  capped_ = *capped;
  ExpectAsExported(**restarted);
}

// The reference that the fields matter: without them the repeats of the rows gone are lost.
TEST_F(CompactedExportTest, AnImportWithoutTheCompactedFieldsLosesTheRepeats) {
  std::vector<v1::SessionChunk> stripped = chunks_;
  v1::SessionHeader* bare = stripped[0].mutable_header();
  bare->clear_compacted_repeats();
  bare->clear_compacted_reward_min();
  bare->clear_compacted_reward_max();
  bare->clear_repeated_transitions();
  absl::StatusOr<std::shared_ptr<Session>> lost = Import(stripped, "lost");
  ASSERT_TRUE(lost.ok()) << lost.status();
  EXPECT_LT((*lost)->Stats().repeats, repeats_);
}

TEST_F(CompactedExportTest, ACompactedRewardRangeTheWrongWayRoundIsRefusedNamingTheField) {
  chunks_[0].mutable_header()->set_compacted_reward_min(600);
  EXPECT_EQ(FieldOf(Import(chunks_, "wrong").status()), "header.compacted_reward_min");
}

}  // namespace
}  // namespace dynamem::server
