// Seeded single-bit flips in what the real dynamemd keeps on disk and writes out: its database
// file and its WAL (the files a SIGKILL leaves), and its export files. Each flip is made on a
// fresh copy; dynamemd is started on the copy (or the flipped export imported into a daemon),
// and every session's answers (GetSession, GetStats, its export, Predict on fixed queries), and
// every snapshot's, restored, are compared with those of the undamaged copy. A flip is harmless
// (every answer identical), detected (what changed answers DATA_LOSS, or the daemon reports
// the lost commits at start; the others answer identically) or silent, which fails the test.
// DYNAMEM_FLIPS (default 120) and DYNAMEM_FLIP_SEED (default 15) choose more or other flips.
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "client/lib/client.h"
#include "client/lib/control_loop.h"
#include "client/lib/ingest_stream.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.pb.h"
#include "gtest/gtest.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/files.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/test_dir.h"

namespace dynamem {
namespace {

// A session without a capacity whose agent learns from Control, one whose log is compacted at
// its checkpoints, and a model-only one with snapshots.
const char* const kSessions[] = {"robot", "capped", "model"};
constexpr char kImported[] = "imported";

// What the daemon answers about one session or snapshot: every call's answer serialized, or
// the status of the first call that failed; and whether ListSessions lists it quarantined.
struct Answer {
  absl::Status status;
  std::string bytes;
  bool quarantined = false;
  bool operator==(const Answer& other) const {
    return status.code() == other.status.code() && bytes == other.bytes;
  }
};
using Answers = std::map<std::string, Answer>;  // by "session NAME" and "snapshot NAME"

std::unique_ptr<Client> Connect(const std::string& address) {
  ClientOptions options;
  options.address = address;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  EXPECT_TRUE(client.ok()) << client.status();
  return client.ok() ? *std::move(client) : nullptr;
}

// GetSession, GetStats (without the daemon-wide figures), the export file's bytes and Predict
// on fixed queries of session `name`. `copy`: a session made by a restore or an import, whose id
// and creation time are the daemon's to choose.
Answer ReadSession(const Client& client, const std::string& name, const std::string& scratch,
                   bool copy) {
  Answer answer;
  const v1::SessionRef ref = SessionName(name);
  absl::StatusOr<v1::Session> session = client.GetSession(ref);
  if (!session.ok()) return {session.status(), ""};
  if (copy) {
    session->clear_id();
    session->clear_created_unix_micros();
  }
  absl::StatusOr<v1::Stats> stats = client.GetStats(ref);
  if (!stats.ok()) return {stats.status(), ""};
  stats->clear_daemon_estimated_bytes();
  stats->clear_memory_budget_bytes();
  const std::string file = scratch + "/answer.export";
  absl::StatusOr<uint64_t> exported = client.Export(ref, file);
  if (!exported.ok()) return {exported.status(), ""};
  std::vector<v1::PredictQuery> queries;
  for (const v1::Transition& t : testing::PendulumTransitions(6, 99)) {
    v1::PredictQuery& q = queries.emplace_back();
    *q.mutable_state() = t.state();
    q.set_action(t.action());
  }
  absl::StatusOr<std::vector<v1::Prediction>> predictions = client.Predict(ref, queries);
  if (!predictions.ok()) return {predictions.status(), ""};
  answer.bytes =
      absl::StrCat(session->SerializeAsString(), stats->SerializeAsString(), testing::Slurp(file));
  for (const v1::Prediction& p : *predictions)
    absl::StrAppend(&answer.bytes, p.SerializeAsString());
  return answer;
}

// Every session's answers, and every snapshot's: its listing, and the answers of the session
// restored from it.
Answers ReadEverything(const Client& client, const std::vector<std::string>& snapshots,
                       const std::string& scratch) {
  Answers answers;
  absl::StatusOr<std::vector<v1::Session>> sessions = client.ListSessions();
  EXPECT_TRUE(sessions.ok()) << sessions.status();
  for (const char* name : kSessions) {
    Answer& answer = answers["session " + std::string(name)];
    answer = ReadSession(client, name, scratch, false);
    for (const v1::Session& s : sessions.ok() ? *sessions : std::vector<v1::Session>()) {
      if (s.name() == name && s.has_quarantine()) answer.quarantined = true;
    }
  }
  absl::StatusOr<std::vector<v1::Snapshot>> listed = client.ListSnapshots();
  for (const std::string& name : snapshots) {
    Answer& answer = answers["snapshot " + name];
    if (!listed.ok()) {
      answer.status = listed.status();
      continue;
    }
    auto it = std::find_if(listed->begin(), listed->end(),
                           [&](const v1::Snapshot& s) { return s.name() == name; });
    if (it == listed->end()) {
      answer.status = absl::NotFoundError(absl::StrCat("snapshot '", name, "' is not listed"));
      continue;
    }
    const std::string restored = "restored-" + name;
    absl::StatusOr<v1::Session> session = client.RestoreSnapshot(name, restored);
    if (!session.ok()) {
      answer.status = session.status();
      continue;
    }
    answer = ReadSession(client, restored, scratch, true);
    answer.bytes.insert(0, it->SerializeAsString());
  }
  return answers;
}

// The tally of the flips of one kind of file.
struct Tally {
  int flips = 0, harmless = 0, detected = 0, refused = 0, silent = 0;
  int quarantined = 0;  // of the detected: a session listed quarantined
};

// Prints each kind's tally and the sum of them (of flips seeded with `seed`); the sum.
Tally PrintTallies(const std::map<std::string, Tally>& tallies, uint64_t seed) {
  Tally all;
  for (const auto& [kind, t] : tallies) {
    std::cout << "corruption through dynamemd: " << kind << ": " << t.flips << " flips, "
              << t.harmless << " harmless, " << t.detected << " detected (" << t.quarantined
              << " with a session listed quarantined), " << t.refused << " refused at start, "
              << t.silent << " silent" << std::endl;
    all.flips += t.flips;
    all.harmless += t.harmless;
    all.detected += t.detected;
    all.quarantined += t.quarantined;
    all.refused += t.refused;
    all.silent += t.silent;
  }
  std::cout << "corruption through dynamemd: " << all.flips << " flips (seed " << seed
            << "): " << all.harmless << " harmless, " << all.detected << " detected ("
            << all.quarantined << " with a session listed quarantined), " << all.refused
            << " refused at start, " << all.silent << " silent" << std::endl;
  return all;
}

class CorruptionDaemonTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::TestDir("corruption_daemon_test"); }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  // The files: sessions under Ingest and Control, snapshots, a clean restart (the first part in
  // the database file), more traffic and a checkpoint, the exports, then a SIGKILL (the rest in
  // the WAL). Copied into dir_/image and dir_/exports.
  void MakeFiles() {
    const std::string live = dir_ + "/live";
    std::filesystem::create_directories(live);
    absl::StatusOr<std::unique_ptr<testing::Dynamemd>> daemon =
        testing::Dynamemd::Start(live, 0, {"--checkpoint_interval_s=1"});
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    std::unique_ptr<Client> client = Connect((*daemon)->address());
    ASSERT_NE(client, nullptr);
    v1::SessionOptions robot = testing::PendulumSession(v1::ALGORITHM_DYNA);
    v1::SessionOptions capped = testing::PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
    capped.mutable_model()->set_capacity(120);
    v1::SessionOptions model = testing::PendulumSession(v1::ALGORITHM_NONE);
    ASSERT_TRUE(client->CreateSession("robot", robot).ok());
    ASSERT_TRUE(client->CreateSession("capped", capped).ok());
    ASSERT_TRUE(client->CreateSession("model", model).ok());
    Traffic(*client, 1);
    ASSERT_TRUE(client->CreateSnapshot(SessionName("model"), "model-first").ok());
    ASSERT_TRUE(client->CreateSnapshot(SessionName("capped"), "capped-first").ok());
    ASSERT_EQ((*daemon)->Stop(), 0) << (*daemon)->log();

    daemon = testing::Dynamemd::Start(live, 0, {"--checkpoint_interval_s=1"});
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    client = Connect((*daemon)->address());
    ASSERT_NE(client, nullptr);
    Traffic(*client, 2);
    ASSERT_TRUE(client->CreateSnapshot(SessionName("model"), "model-second").ok());
    absl::SleepFor(absl::Milliseconds(1500));  // a checkpoint of every session
    std::filesystem::create_directories(dir_ + "/exports");
    for (const char* name : kSessions) {
      const std::string file = dir_ + "/exports/" + name + ".export";
      ASSERT_TRUE(client->Export(SessionName(name), file).ok());
      exports_.push_back(file);
    }
    (*daemon)->Kill();
    std::filesystem::create_directories(dir_ + "/image");
    for (const auto& entry : std::filesystem::directory_iterator(live)) {
      if (entry.path().filename().string().rfind("dynamem.db", 0) == 0) {
        std::filesystem::copy_file(entry.path(),
                                   dir_ + "/image/" + entry.path().filename().string());
      }
    }
    ASSERT_GT(std::filesystem::file_size(dir_ + "/image/dynamem.db-wal"), 0u);
    std::cout << "corruption through dynamemd: database " << std::filesystem::file_size(image_db())
              << " bytes, WAL " << std::filesystem::file_size(image_db() + "-wal")
              << " bytes, exports";
    for (const std::string& file : exports_) std::cout << " " << std::filesystem::file_size(file);
    std::cout << " bytes" << std::endl;
  }

  // A batch of 100 into every session (sequence `round`), and 80 Control steps of "robot".
  void Traffic(const Client& client, uint64_t round) {
    for (const char* name : kSessions) {
      absl::StatusOr<std::unique_ptr<IngestStream>> ingest =
          client.OpenIngest(SessionName(name), "logger");
      ASSERT_TRUE(ingest.ok()) << ingest.status();
      const std::vector<v1::Transition> rows =
          testing::PendulumTransitions(100, round * 10 + std::string(name).size());
      ASSERT_TRUE((*ingest)->Send(round, rows).ok());
      ASSERT_TRUE((*ingest)->Close().ok());
    }
    ControlLoopOptions options;
    options.client_id = "robot-1";
    absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
        client.OpenControl(SessionName("robot"), options);
    ASSERT_TRUE(loop.ok()) << loop.status();
    const PendulumDynamics dynamics = *PendulumDynamics::Create({});
    std::mt19937_64 random(round);
    std::uniform_real_distribution<double> uniform(-1, 1);
    double state[2] = {uniform(random), uniform(random)};
    absl::StatusOr<int> action = (*loop)->Start(state);
    for (int step = 0; step < 80 && action.ok(); ++step) {
      const double u[1] = {-3.0 + 3.0 * *action};
      double next[2];
      ASSERT_TRUE(dynamics.Step(state, u, next).ok());
      state[0] = next[0];
      state[1] = next[1];
      action = (*loop)->Step(testing::PendulumReward(next), state);
    }
    ASSERT_TRUE(action.ok()) << action.status();
    ASSERT_TRUE((*loop)->Close().ok());
  }

  // A fresh copy of the image as dir_/NAME; the database's path.
  std::string CopyImage(const std::string& name) {
    const std::string to = dir_ + "/" + name;
    std::filesystem::remove_all(to);
    std::filesystem::copy(dir_ + "/image", to);
    return to + "/dynamem.db";
  }

  // dynamemd on the copy dir_/NAME: its answers, or the status of its start when it does not
  // start; `log` gets its output.
  absl::StatusOr<Answers> Serve(const std::string& name, std::string* log) {
    const std::string folder = dir_ + "/" + name;
    absl::StatusOr<std::unique_ptr<testing::Dynamemd>> daemon =
        testing::Dynamemd::Start(folder, 0, {});
    *log = testing::Slurp(folder + "/dynamemd.log");
    if (!daemon.ok()) return daemon.status();
    std::unique_ptr<Client> client = Connect((*daemon)->address());
    if (client == nullptr) return absl::UnavailableError("no connection");
    Answers answers = ReadEverything(*client, snapshots_, folder);
    *log = (*daemon)->log();
    (*daemon)->Kill();
    return answers;
  }

  // Each undamaged export imported into the daemon of `client` as kImported, read, and deleted
  // again: the answers, in the order of exports_.
  void ReadTheImportedExports(const Client& client, std::vector<Answer>* imported) {
    for (const std::string& file : exports_) {
      ASSERT_TRUE(client.Import(file, kImported).ok());
      imported->push_back(ReadSession(client, kImported, dir_, true));
      ASSERT_TRUE(imported->back().status.ok()) << imported->back().status;
      ASSERT_TRUE(client.DeleteSession(SessionName(kImported)).ok());
    }
  }

  // A flipped copy of export `export_index` imported through `client`: DATA_LOSS (detected),
  // read as `undamaged` (harmless) or anything else (silent, a failure at `where`).
  void TryAFlippedExport(const Client& client, const std::string& file, const Answer& undamaged,
                         const std::string& where, Tally* tally) {
    const absl::StatusOr<v1::Session> s = client.Import(file, kImported);
    if (s.status().code() == absl::StatusCode::kDataLoss) {
      ++tally->detected;
    } else if (s.ok() && ReadSession(client, kImported, dir_, true) == undamaged) {
      ++tally->harmless;
    } else {
      ++tally->silent;
      ADD_FAILURE() << where << ": imported as " << s.status();
    }
    if (s.ok()) {
      EXPECT_TRUE(client.DeleteSession(SessionName(kImported)).ok());
    }
  }

  // dynamemd on the flipped copy "trial": refused at start, or every answer as in `reference`
  // (harmless) or DATA_LOSS (detected; a snapshot the start's lost commits took may be gone),
  // a quarantined session answering DATA_LOSS; anything else is silent, a failure at `where`.
  void TryAFlippedDatabase(const Answers& reference, const std::string& where, Tally* tally) {
    std::string trial_log;
    const absl::StatusOr<Answers> answers = Serve("trial", &trial_log);
    if (!answers.ok()) {
      ++tally->refused;
      std::cout << where << ": refused at start: " << trial_log.substr(0, 400) << std::endl;
      return;
    }
    const bool lost_commits = trial_log.find("lost committed writes") != std::string::npos;
    bool detected = false, silent = false, quarantined = false;
    for (const auto& [what, answer] : *answers) {
      quarantined |= answer.quarantined;
      // Listed quarantined, a session answers every call DATA_LOSS.
      if (answer.quarantined) {
        EXPECT_EQ(answer.status.code(), absl::StatusCode::kDataLoss) << where;
      }
      if (answer == reference.at(what)) continue;
      if (answer.status.code() == absl::StatusCode::kDataLoss ||
          (lost_commits && what.rfind("snapshot ", 0) == 0 &&
           answer.status.code() == absl::StatusCode::kNotFound)) {
        detected = true;
        continue;
      }
      silent = true;
      ADD_FAILURE() << where << ": " << what << " changed silently"
                    << (answer.status.ok() ? "" : ": " + answer.status.ToString());
    }
    if (silent) {
      ++tally->silent;
    } else if (detected || lost_commits) {
      ++tally->detected;
      tally->quarantined += quarantined ? 1 : 0;
    } else {
      ++tally->harmless;
    }
  }

  std::string image_db() const { return dir_ + "/image/dynamem.db"; }

  std::string dir_;
  std::vector<std::string> exports_;
  const std::vector<std::string> snapshots_ = {"capped-first", "model-first", "model-second"};
};

TEST_F(CorruptionDaemonTest, RandomBitFlipsAreHarmlessOrDetectedThroughTheDaemon) {
  MakeFiles();
  if (HasFatalFailure()) return;
  std::string log;
  CopyImage("reference");
  const absl::StatusOr<Answers> reference = Serve("reference", &log);
  ASSERT_TRUE(reference.ok()) << reference.status();
  for (const auto& [what, answer] : *reference) {
    ASSERT_TRUE(answer.status.ok()) << what << ": " << answer.status;
  }
  // The comparison is sound: the undamaged copy, served again, answers the same.
  CopyImage("again");
  const absl::StatusOr<Answers> again = Serve("again", &log);
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_TRUE(*again == *reference);

  // The undamaged exports, each imported into the reference daemon's copy.
  CopyImage("importer");
  absl::StatusOr<std::unique_ptr<testing::Dynamemd>> daemon =
      testing::Dynamemd::Start(dir_ + "/importer", 0, {});
  ASSERT_TRUE(daemon.ok()) << daemon.status();
  std::unique_ptr<Client> client = Connect((*daemon)->address());
  ASSERT_NE(client, nullptr);
  std::vector<Answer> imported;
  ASSERT_NO_FATAL_FAILURE(ReadTheImportedExports(*client, &imported));

  const char* flips_env = std::getenv("DYNAMEM_FLIPS");
  const char* seed_env = std::getenv("DYNAMEM_FLIP_SEED");
  const int flips = flips_env != nullptr ? std::atoi(flips_env) : 120;
  const uint64_t seed = seed_env != nullptr ? std::strtoull(seed_env, nullptr, 10) : 15;
  std::mt19937_64 random(seed);
  std::map<std::string, Tally> tallies;  // by kind of file
  for (int flip = 0; flip < flips; ++flip) {
    const int kind = flip % 3;  // the database, its WAL, an export file
    const size_t export_index =
        std::uniform_int_distribution<size_t>(0, exports_.size() - 1)(random);
    std::string file;
    if (kind == 2) {
      file = dir_ + "/flipped.export";
      std::filesystem::copy_file(exports_[export_index], file,
                                 std::filesystem::copy_options::overwrite_existing);
    } else {
      file = CopyImage("trial") + (kind == 0 ? "" : "-wal");
    }
    const uint64_t size = std::filesystem::file_size(file);
    const uint64_t byte = std::uniform_int_distribution<uint64_t>(0, size - 1)(random);
    const int bit = std::uniform_int_distribution<int>(0, 7)(random);
    testing::FlipBit(file, byte, bit);
    const std::string where = absl::StrCat("flip ", flip, " (seed ", seed,
                                           "): ", std::filesystem::path(file).filename().string(),
                                           " byte ", byte, " bit ", bit);
    Tally& tally = tallies[kind == 0 ? "database" : kind == 1 ? "WAL" : "export file"];
    ++tally.flips;
    if (kind == 2) {
      TryAFlippedExport(*client, file, imported[export_index], where, &tally);
    } else {
      TryAFlippedDatabase(*reference, where, &tally);
    }
  }
  EXPECT_EQ(PrintTallies(tallies, seed).silent, 0);
}

}  // namespace
}  // namespace dynamem
