// The integrity features through the real dynamemd: `dynamemd --check` on a clean and on a
// damaged database (its exit status and its lines), a damaged session quarantined at start while
// the others serve, a bit flipped under a running daemon quarantined by its background check,
// RepairSession, and the export stream's chunk checksums both ways.
#include <fcntl.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/lib/grpc_status.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/chunk_checksum.h"
#include "proto/convert/status_details.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/files.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/spawn.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;

class IntegrityDaemonTest : public testing::DaemonTest {
 protected:
  IntegrityDaemonTest() : DaemonTest("integrity_daemon_test") {}

  void Create(const std::string& name) {
    const grpc::Status status =
        DaemonTest::Create(name, testing::PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING));
    ASSERT_TRUE(status.ok()) << status.error_message();
  }
  grpc::Status Get(const std::string& name, v1::Session* session) {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    request.mutable_session()->set_name(name);
    return stub_->GetSession(&context, request, session);
  }
  // `dynamemd --check --db` on the test's database: the exit status and the output.
  int Check(std::string* output) {
    const std::string binary = testing::BinaryDir() + "/dynamemd";
    const std::string out = dir_ + "/check.out";
    absl::StatusOr<pid_t> pid = testing::SpawnLogged({binary, "--check", "--db", daemon_->db()},
                                                     out, /*append=*/false, /*new_group=*/false);
    EXPECT_TRUE(pid.ok()) << pid.status();
    if (!pid.ok()) return -1;
    int status = 0;
    waitpid(*pid, &status, 0);
    *output = testing::Slurp(out);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  void ExecRaw(const std::string& sql) {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(daemon_->db().c_str(), &db), SQLITE_OK);
    EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK) << sql;
    sqlite3_close(db);
  }
};

TEST_F(IntegrityDaemonTest, CheckQuarantineAndRepairThroughTheDaemon) {
  Create("damaged");
  Create("sound");
  ASSERT_EQ(daemon_->Stop(), 0);
  std::string output;
  EXPECT_EQ(Check(&output), 0) << output;
  EXPECT_THAT(output, HasSubstr(": 0 findings"));

  ExecRaw("UPDATE sessions SET options = x'00' WHERE name = 'damaged'");
  EXPECT_EQ(Check(&output), 1) << output;
  EXPECT_THAT(output, HasSubstr("dynamemd --check: sessions, session 'damaged' (id "));
  EXPECT_THAT(output, HasSubstr("does not match its checksum"));
  EXPECT_THAT(output, HasSubstr(": 1 finding"));

  Start();
  EXPECT_THAT(daemon_->log(), HasSubstr("1 quarantined"));
  EXPECT_THAT(daemon_->log(), HasSubstr("session 'damaged' is quarantined"));
  v1::Session session;
  const grpc::Status quarantined = Get("damaged", &session);
  EXPECT_EQ(quarantined.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_EQ(ReasonOf(FromGrpcStatus(quarantined)), reason::kSessionQuarantined);
  EXPECT_THAT(quarantined.error_message(), HasSubstr("sessions row"));
  EXPECT_TRUE(Get("sound", &session).ok());

  // Its own row is damaged: nothing of it can be trusted to repair.
  grpc::ClientContext context;
  v1::RepairSessionRequest repair;
  repair.mutable_session()->set_name("damaged");
  v1::RepairSessionResponse repaired;
  const grpc::Status refused = stub_->RepairSession(&context, repair, &repaired);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(refused.error_message(), HasSubstr("restore a snapshot into it or delete it"));
  grpc::ClientContext delete_context;
  v1::DeleteSessionRequest remove;
  remove.mutable_session()->set_name("damaged");
  v1::DeleteSessionResponse removed;
  EXPECT_TRUE(stub_->DeleteSession(&delete_context, remove, &removed).ok());
  ASSERT_EQ(daemon_->Stop(), 0);
  EXPECT_EQ(Check(&output), 0) << output;
}

TEST_F(IntegrityDaemonTest, ExportedChunksAreSealedAndADamagedImportIsRefused) {
  Create("source");
  grpc::ClientContext context;
  v1::ExportSessionRequest request;
  request.mutable_session()->set_name("source");
  auto reader = stub_->ExportSession(&context, request);
  std::vector<v1::SessionChunk> chunks;
  v1::SessionChunk chunk;
  while (reader->Read(&chunk)) chunks.push_back(chunk);
  ASSERT_TRUE(reader->Finish().ok());
  ASSERT_FALSE(chunks.empty());
  for (const v1::SessionChunk& c : chunks) EXPECT_EQ(c.checksum(), ChunkChecksum(c));

  chunks[0].mutable_header()->set_name("copy");  // its checksum left as exported
  grpc::ClientContext import_context;
  v1::Session session;
  auto writer = stub_->ImportSession(&import_context, &session);
  for (const v1::SessionChunk& c : chunks) writer->Write(c);
  writer->WritesDone();
  const grpc::Status status = writer->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_THAT(status.error_message(), HasSubstr("chunks[0].checksum"));
  EXPECT_EQ(Get("copy", &session).error_code(), grpc::StatusCode::NOT_FOUND);
}

// One bit of a stored state flipped in the database file while the daemon serves: the
// background check finds the row, quarantines its session (its calls answer DATA_LOSS naming
// the row) and the other session serves on.
TEST_F(IntegrityDaemonTest, TheBackgroundCheckQuarantinesASessionDamagedWhileServing) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--check_interval_s=1"});
  Create("damaged");
  Create("sound");
  constexpr double kMarker = 0.000123456789012345678;  // a state found once in the file
  std::vector<v1::Transition> rows = testing::PendulumTransitions(50, 3);
  rows[10].set_state(0, kMarker);
  {
    grpc::ClientContext context;
    auto stream = stub_->Ingest(&context);
    v1::IngestRequest request;
    request.mutable_session()->set_name("damaged");
    request.set_client_id("logger");
    request.set_sequence(1);
    for (const v1::Transition& t : rows) *request.add_transitions() = t;
    ASSERT_TRUE(stream->Write(request));
    stream->WritesDone();
    v1::IngestResponse ack;
    ASSERT_TRUE(stream->Read(&ack));
    ASSERT_TRUE(stream->Finish().ok());
  }
  // The WAL copied into the database file, then the marker's lowest bit flipped there.
  ExecRaw("PRAGMA wal_checkpoint(FULL)");
  const std::string file = testing::Slurp(daemon_->db());
  char marker[8];
  std::memcpy(marker, &kMarker, 8);
  const size_t at = file.find(std::string(marker, 8));
  ASSERT_NE(at, std::string::npos);
  ASSERT_EQ(file.find(std::string(marker, 8), at + 1), std::string::npos);
  const int fd = open(daemon_->db().c_str(), O_WRONLY);
  ASSERT_GE(fd, 0);
  const char flipped = static_cast<char>(file[at] ^ 1);
  ASSERT_EQ(pwrite(fd, &flipped, 1, static_cast<off_t>(at)), 1);
  close(fd);

  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (daemon_->log().find("session_quarantined") == std::string::npos &&
         absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(100));
  }
  EXPECT_THAT(daemon_->log(), HasSubstr("session_quarantined session=damaged"));
  v1::Session session;
  const grpc::Status quarantined = Get("damaged", &session);
  EXPECT_EQ(quarantined.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_EQ(ReasonOf(FromGrpcStatus(quarantined)), reason::kSessionQuarantined);
  EXPECT_THAT(quarantined.error_message(), HasSubstr("transitions, session 'damaged'"));
  EXPECT_THAT(quarantined.error_message(), HasSubstr("row 10: does not match its checksum"));
  EXPECT_TRUE(Get("sound", &session).ok());
}

}  // namespace
}  // namespace dynamem
