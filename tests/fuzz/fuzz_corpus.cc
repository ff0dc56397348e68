// fuzz_corpus DIR: writes the seed corpora of the fuzz targets into DIR/<target>/: export files
// as Client::Export writes them (through a real SessionManager and SessionFileWriter), agent
// checkpoints of every kind as SaveState writes them, CSV tables, memory operation sequences and
// request sequences. The same program writes the same bytes on every run (seeded).
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/session_file.h"
#include "core/rl/environment.h"
#include "core/rl/runner.h"
#include "proto/convert/admin.h"
#include "proto/convert/transitions.h"
#include "server/service/session_stream.h"
#include "server/session/session_manager.h"
#include "server/store/store.h"
#include "tests/fuzz/fuzz_agents.h"
#include "tests/fuzz/fuzz_sessions.h"

namespace dynamem::fuzz {
namespace {

void Write(const std::string& dir, const std::string& name, const std::string& bytes) {
  std::filesystem::create_directories(dir);
  std::ofstream out(dir + "/" + name, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    std::fprintf(stderr, "fuzz_corpus: cannot write %s/%s\n", dir.c_str(), name.c_str());
    std::exit(1);
  }
}

std::string Bytes(std::mt19937_64& rng, size_t n) {
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng() & 0xff);
  return s;
}

void Checkpoints(const std::string& dir) {
  for (int k = 0; k < kNumFuzzAgentKinds; ++k) {
    std::unique_ptr<TdAgent> agent = MakeFuzzAgent(kFuzzAgentKinds[k]);
    SimulatedEnvironment env = *SimulatedEnvironment::Create(FuzzDynamics(), FuzzTask());
    RunOptions options;
    options.num_trials = 2;
    if (!RunTrials(env, *agent, options).ok()) std::exit(1);
    std::string state;
    if (!agent->SaveState(&state).ok()) std::exit(1);
    for (int mode = 0; mode < 2; ++mode) {
      Write(dir, absl::StrCat("agent", k, "_mode", mode), std::string{char(k), char(mode)} + state);
    }
  }
  std::mt19937_64 rng(3);
  Write(dir, "codec", std::string{0, 2, 12} + Bytes(rng, 12) + Bytes(rng, 64));
}

void Csvs(const std::string& dir) {
  Write(dir, "memory", "x1,x2,y\n0,1,2\n3.5,-4e-3,1e10\n\n-0,7,8\n");
  Write(dir, "spaces_cr", " theta , omega \r\n 1 , 2 \r\n3,4\r\n");
  Write(dir, "transitions",
        "theta,omega,action,reward,next_theta,next_omega,terminal\n0.1,0.2,1,-0.5,0.11,0.19,0\n");
  Write(dir, "bad_cell", "a,b\n1,x\n");
  Write(dir, "ragged", "a,b,c\n1,2\n");
  Write(dir, "quoted", "\"a,b\",\"say \"\"hi\"\"\",\"two\nlines\"\n\"1.5\",2,3\n");
}

void MemoryOps(const std::string& dir) {
  std::mt19937_64 rng(5);
  for (int i = 0; i < 6; ++i) {
    // shape, capacity, scales, periods, then operations
    const std::string config = {char(i * 5), char(i % 2 ? 140 + i : 0), char(i % 3 ? 0x1b : 0),
                                char(i % 2 ? 0x05 : 0)};
    Write(dir, absl::StrCat("ops", i), config + Bytes(rng, 300 + 250 * i));
  }
}

// The requests a robot, a logger and an operator send, against preset sessions.
std::string RequestSequence(int variant) {
  std::string in;
  for (int s = 0; s < 3; ++s) {
    const int algorithm = (variant + s * 2) % 6;  // none, sarsa, q, dyna, ps, la dyna
    in += Record(SessionOp::kCreatePreset,
                 std::string{char(algorithm), char(s == 1 ? 8 : 0), char(s)});
  }
  std::mt19937_64 rng(11 + variant);
  for (int i = 0; i < 24; ++i) {
    const char session = static_cast<char>(rng() % 3);
    in += Record(SessionOp::kPresetStep,
                 std::string{session, char(rng() % 2), char(i % 8 == 0), char(3),
                             char(rng() & 0xff), char(rng() & 0xff), char(rng() & 0xff)},
                 i % 3 == 0);
    if (i % 4 == 0) {
      in += Record(SessionOp::kPresetIngest,
                   std::string{session, char(rng() % 2), char(6)} + Bytes(rng, 24));
    }
  }
  v1::PredictRequest predict;
  predict.mutable_session()->set_name(PresetName(0));
  v1::PredictQuery* q = predict.add_queries();
  q->add_state(0.1);
  q->add_state(-0.2);
  q->set_action(1);
  in += Record(SessionOp::kPredict, predict);
  v1::GetStatsRequest stats;
  stats.mutable_session()->set_name(PresetName(1));
  in += Record(SessionOp::kStats, stats);
  if (variant % 2 == 0) {
    v1::CreateSnapshotRequest snapshot;
    snapshot.mutable_session()->set_name(PresetName(2));
    snapshot.set_name("snap");
    in += Record(SessionOp::kCreateSnapshot, snapshot);
    v1::RestoreSnapshotRequest restore;
    restore.set_snapshot("snap");
    restore.set_new_session("restored");
    in += Record(SessionOp::kRestoreSnapshot, restore);
  }
  v1::ExportSessionRequest exported;
  exported.mutable_session()->set_name(PresetName(variant % 3));
  in += Record(SessionOp::kExport, exported);
  in += Record(SessionOp::kCheckpoint, "");
  in += Record(SessionOp::kRestart, "");
  v1::ControlRequest control;
  control.mutable_session()->set_name(PresetName(0));
  control.set_client_id("raw");
  control.set_step(1);
  control.set_episode_start(true);
  control.add_state(0.5);
  control.add_state(0.5);
  in += Record(SessionOp::kControl, control);
  control.clear_session();
  control.set_step(2);
  control.set_episode_start(false);
  control.add_previous_state(0.5);
  control.add_previous_state(0.5);
  control.set_previous_action(0);
  control.set_reward(-1);
  in += Record(SessionOp::kControl, control);
  in += Record(SessionOp::kHalfClose, "");
  v1::GetClientRequest client;
  client.mutable_session()->set_name(PresetName(0));
  client.set_client_id("robot-0");
  in += Record(SessionOp::kClient, client);
  return in;
}

// A session with ingested and controlled transitions, exported as Client::Export writes it.
void Exports(const std::string& dir, const std::string& work) {
  for (int variant = 0; variant < 2; ++variant) {
    std::filesystem::remove_all(work);
    std::filesystem::create_directories(work);
    server::StoreOptions options;
    options.path = work + "/dynamem.db";
    std::unique_ptr<server::Store> store = *server::Store::Open(options);
    std::unique_ptr<server::SessionManager> manager =
        *server::SessionManager::Open(store.get(), server::SessionManagerOptions());
    v1::CreateSessionRequest create;
    create.set_name("exported");
    *create.mutable_options() = PresetOptions(variant == 0 ? 0 : 1, 0);
    std::shared_ptr<server::Session> session = *manager->Create(FromProto(create));
    v1::IngestRequest ingest;
    ingest.set_client_id("logger");
    ingest.set_sequence(1);
    for (int i = 0; i < 12; ++i) {
      v1::Transition* t = ingest.add_transitions();
      t->add_state(-3 + 0.5 * i);
      t->add_state(0.1 * i);
      t->set_action(i % 3);
      t->set_reward(-1);
      t->add_next_state(-2.9 + 0.5 * i);
      t->add_next_state(0.1 * i - 0.05);
    }
    if (!session
             ->Ingest("i:logger", ingest.sequence(), FromProto(ingest.transitions()),
                      [](absl::Status, uint64_t) {})
             .ok()) {
      std::exit(1);
    }
    if (!store->Flush().ok()) std::exit(1);
    const std::string path = absl::StrCat(dir, "/export", variant);
    std::filesystem::create_directories(dir);
    std::unique_ptr<SessionFileWriter> writer = *SessionFileWriter::Create(path);
    absl::StatusOr<std::unique_ptr<server::ExportStream>> stream =
        server::ExportStream::Begin(*manager, server::SessionRef::Named("exported"));
    absl::Status s = stream.status();
    v1::SessionChunk chunk;
    for (absl::StatusOr<bool> more = true; s.ok() && *more; chunk.Clear()) {
      more = (*stream)->Next(&chunk);
      s = more.status();
      if (s.ok() && *more) s = writer->Append(chunk);
    }
    if (!s.ok() || !writer->Commit().ok()) std::exit(1);
  }
  std::filesystem::remove_all(work);
}

}  // namespace
}  // namespace dynamem::fuzz

int main(int argc, char** argv) {
  using namespace dynamem::fuzz;
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_corpus DIR\n");
    return 2;
  }
  const std::string dir = argv[1];
  Checkpoints(dir + "/checkpoint_fuzz");
  Csvs(dir + "/csv_fuzz");
  MemoryOps(dir + "/memory_fuzz");
  for (int v = 0; v < 4; ++v) {
    Write(dir + "/session_fuzz", absl::StrCat("requests", v), RequestSequence(v));
  }
  Exports(dir + "/session_file_fuzz",
          (std::filesystem::temp_directory_path() / "fuzz_corpus_work").string());
  return 0;
}
