// The request handlers against an in-process daemon: the input is a sequence of serialized
// dynamem.v1 requests (framing in fuzz_sessions.h) played against a SessionManager over a real
// Store in a fresh temporary folder, the way DynamemService plays them (the same lookups, client
// keys and stream rules; a Control step's learning made at once or left pending). Besides "no
// crash, no sanitizer report":
//   - every refusal has a message and is never UNKNOWN, INTERNAL or DATA_LOSS;
//   - every commit callback runs once, OK;
//   - once learned and flushed, a session's log holds its memory and its repeats (without a
//     capacity) or at least its memory (with one), and no client's durable number passes its
//     accepted one;
//   - an exported session imported as a copy answers every prediction as the original does;
//   - after a restart (the manager and the store closed and opened again) every session is back
//     with the same log, memory, numbering and answers.
// A broken invariant aborts.
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "google/protobuf/stubs/logging.h"
#include "proto/convert/admin.h"
#include "proto/convert/predictions.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/transitions.h"
#include "server/service/session_stream.h"
#include "server/session/session_manager.h"
#include "server/store/store.h"
#include "tests/fuzz/fuzz_input.h"
#include "tests/fuzz/fuzz_sessions.h"

namespace dynamem::fuzz {
namespace {

using server::ControlAnswer;
using server::Session;
using server::SessionManager;
using server::SessionStats;

constexpr int kMaxRecords = 200;

v1::SessionRef Ref(const std::string& name) {
  v1::SessionRef ref;
  ref.set_name(name);
  return ref;
}

// Every refusal must be one the service may give a client.
void CheckStatus(const absl::Status& s, const char* what) {
  if (s.ok()) return;
  if (s.message().empty() || absl::IsUnknown(s) || absl::IsInternal(s) || absl::IsDataLoss(s)) {
    std::fprintf(stderr, "%s: %s\n", what, s.ToString().c_str());
    Fail("a refusal the service must not give");
  }
}

// As DynamemService's ClientKey.
absl::StatusOr<std::string> ClientKey(absl::string_view prefix, const std::string& client_id) {
  if (client_id.empty() || client_id.size() > 128) {
    return absl::InvalidArgumentError("client_id must be 1 to 128 bytes");
  }
  return absl::StrCat(prefix, client_id);
}

// What a restart or a copy must give back of a session.
struct Picture {
  uint64_t log_size = 0, memory_size = 0;
  std::string answers;  // serialized Predict answers over a grid, or the refusal
  bool operator==(const Picture& o) const {
    return log_size == o.log_size && memory_size == o.memory_size && answers == o.answers;
  }
};

class SessionFuzzer {
 public:
  explicit SessionFuzzer(std::string dir) : dir_(std::move(dir)) { Open(); }
  ~SessionFuzzer() {
    Drain();
    Close();
  }

  void Play(FuzzInput& in) {
    for (int r = 0; r < kMaxRecords && !in.empty(); ++r) {
      const uint8_t op = in.Byte();
      const absl::string_view payload = in.Blob();
      Do(static_cast<SessionOp>((op & 0x1f) % static_cast<int>(SessionOp::kNumOps)), payload,
         (op & 0x80) != 0);
    }
    Drain();
    Check();
  }

 private:
  struct Stream {
    std::shared_ptr<Session> session;
    std::string key;
  };
  struct PresetClient {
    uint64_t step = 0;
    std::vector<double> state;
    int action = -1;  // answered for `state`; -1: no episode
  };

  void Open() {
    server::StoreOptions options;
    options.path = dir_ + "/dynamem.db";
    absl::StatusOr<std::unique_ptr<server::Store>> store = server::Store::Open(options);
    if (!store.ok()) Fail("the store does not open");
    store_ = *std::move(store);
    absl::StatusOr<std::unique_ptr<SessionManager>> manager =
        SessionManager::Open(store_.get(), server::SessionManagerOptions());
    if (!manager.ok()) {
      std::fprintf(stderr, "%s\n", manager.status().ToString().c_str());
      Fail("the sessions do not load");
    }
    manager_ = *std::move(manager);
  }
  void Close() {
    control_ = {};
    ingest_ = {};
    import_.reset();
    manager_.reset();
    store_.reset();
  }
  // Every pending step learned and every append committed.
  void Drain() {
    for (const std::shared_ptr<Session>& s : manager_->List()) s->LearnPending();
    CheckStatus(store_->Flush(), "Flush");
    if (callbacks_expected_ != callbacks_run_.load()) Fail("a commit callback did not run");
  }

  template <typename Request>
  bool Parse(absl::string_view payload, Request* request) {
    return request->ParseFromArray(payload.data(), static_cast<int>(payload.size()));
  }
  absl::StatusOr<std::shared_ptr<Session>> Find(const v1::SessionRef& ref) {
    absl::StatusOr<std::shared_ptr<Session>> s = manager_->Find(FromProto(ref));
    CheckStatus(s.status(), "Find");
    return s;
  }
  // A unary call on the request's session, as the service's handlers make it.
  template <typename Request>
  void SessionCall(absl::string_view payload,
                   absl::FunctionRef<absl::Status(Session&, const Request&)> call,
                   const char* what) {
    Request request;
    if (!Parse(payload, &request)) return;
    if (auto s = Find(request.session()); s.ok()) CheckStatus(call(**s, request), what);
  }
  // A callback for an append: runs once, on the store's thread, with an OK status.
  std::function<void(absl::Status, uint64_t)> OnIngested() {
    ++callbacks_expected_;
    return [this](absl::Status s, uint64_t) {
      CheckStatus(s, "an ingest commit");
      if (!s.ok()) Fail("an ingest commit failed");
      ++callbacks_run_;
    };
  }

  // A session of the preset options and names the payload's bytes choose.
  void CreatePreset(absl::string_view payload) {
    FuzzInput p(reinterpret_cast<const uint8_t*>(payload.data()), payload.size());
    v1::CreateSessionRequest request;
    *request.mutable_options() = PresetOptions(p.Byte(), p.Byte() % 32);
    request.set_name(PresetName(p.Byte()));
    CheckStatus(manager_->Create(FromProto(request)).status(), "Create");
  }

  // Act, Predict, LeadIn or GetStats (`op`) of the session the payload's request names.
  void Query(SessionOp op, absl::string_view payload) {
    switch (op) {
      case SessionOp::kAct:
        return SessionCall<v1::ActRequest>(
            payload,
            [](Session& s, const v1::ActRequest& r) {
              return s.Act(absl::MakeConstSpan(r.state().data(), r.state().size()), r.explore())
                  .status();
            },
            "Act");
      case SessionOp::kPredict:
        return SessionCall<v1::PredictRequest>(
            payload,
            [](Session& s, const v1::PredictRequest& r) {
              return s.Predict(FromProto(r.queries())).status();
            },
            "Predict");
      case SessionOp::kLeadIn:
        return SessionCall<v1::LeadInRequest>(
            payload,
            [](Session& s, const v1::LeadInRequest& r) {
              return s.LeadIn(absl::MakeConstSpan(r.target().data(), r.target().size())).status();
            },
            "LeadIn");
      default: {
        v1::GetStatsRequest request;
        if (!Parse(payload, &request)) return;
        if (auto s = Find(request.session()); s.ok()) (*s)->Stats();
      }
    }
  }

  // The numbering of the payload's client, as a Control and as an Ingest client: never durable
  // past what was accepted.
  void CheckClientNumbering(absl::string_view payload) {
    v1::GetClientRequest request;
    if (!Parse(payload, &request)) return;
    auto s = Find(request.session());
    if (!s.ok()) return;
    for (const char* prefix : {"c:", "i:"}) {
      absl::StatusOr<std::string> key = ClientKey(prefix, request.client_id());
      if (!key.ok()) break;
      const Session::Numbering n = (*s)->ClientNumbering(*key);
      if (n.durable > n.last) Fail("a durable number above the accepted one");
    }
  }

  // CreateSnapshot, RestoreSnapshot or DeleteSnapshot (`op`) as the payload's request asks.
  void SnapshotCall(SessionOp op, absl::string_view payload) {
    if (op == SessionOp::kCreateSnapshot) {
      v1::CreateSnapshotRequest request;
      if (Parse(payload, &request)) {
        CheckStatus(manager_->CreateSnapshot(FromProto(request)).status(), "CreateSnapshot");
      }
    } else if (op == SessionOp::kRestoreSnapshot) {
      v1::RestoreSnapshotRequest request;
      if (Parse(payload, &request)) {
        CheckStatus(manager_->RestoreSnapshot(FromProto(request)).status(), "RestoreSnapshot");
      }
    } else {
      v1::DeleteSnapshotRequest request;
      if (Parse(payload, &request)) {
        CheckStatus(manager_->DeleteSnapshot(request.snapshot()), "DeleteSnapshot");
      }
    }
  }

  // The payload's chunk into the import under way (a new one if none is), which `finish` ends.
  void ImportChunk(absl::string_view payload, bool finish) {
    v1::SessionChunk chunk;
    if (!Parse(payload, &chunk)) return;
    // As the ImportReactor: a refused chunk ends the import.
    if (import_ == nullptr) import_ = std::make_unique<server::ImportStream>(manager_.get());
    if (absl::Status s = import_->Add(std::move(chunk)); !s.ok()) {
      CheckStatus(s, "Import");
      import_.reset();
      return;
    }
    if (finish) {
      CheckStatus(import_->Finish().status(), "Import");
      import_.reset();
    }
  }

  // The open Control stream half-closes: its steps' durability is awaited, as the reactor does.
  void HalfClose() {
    if (control_.session == nullptr) return;
    ++callbacks_expected_;
    control_.session->WhenDurable(control_.key, [this](absl::Status s) {
      CheckStatus(s, "WhenDurable");
      ++callbacks_run_;
    });
    control_ = {};
  }

  void Do(SessionOp op, absl::string_view payload, bool flag) {
    switch (op) {
      case SessionOp::kCreate: {
        v1::CreateSessionRequest request;
        if (Parse(payload, &request))
          CheckStatus(manager_->Create(FromProto(request)).status(), "Create");
        break;
      }
      case SessionOp::kCreatePreset:
        CreatePreset(payload);
        break;
      case SessionOp::kDelete: {
        v1::DeleteSessionRequest request;
        if (Parse(payload, &request))
          CheckStatus(manager_->Delete(FromProto(request.session())), "Delete");
        break;
      }
      case SessionOp::kControl: {
        v1::ControlRequest request;
        if (Parse(payload, &request)) Control(request, flag);
        break;
      }
      case SessionOp::kIngest: {
        v1::IngestRequest request;
        if (Parse(payload, &request)) Ingest(request);
        break;
      }
      case SessionOp::kAct:
      case SessionOp::kPredict:
      case SessionOp::kLeadIn:
      case SessionOp::kStats:
        Query(op, payload);
        break;
      case SessionOp::kClient:
        CheckClientNumbering(payload);
        break;
      case SessionOp::kCreateSnapshot:
      case SessionOp::kRestoreSnapshot:
      case SessionOp::kDeleteSnapshot:
        SnapshotCall(op, payload);
        break;
      case SessionOp::kList:
        manager_->List();
        CheckStatus(manager_->ListSnapshots().status(), "ListSnapshots");
        break;
      case SessionOp::kExport: {
        v1::ExportSessionRequest request;
        if (Parse(payload, &request)) ExportAndCopy(request.session());
        break;
      }
      case SessionOp::kImportChunk:
        ImportChunk(payload, flag);
        break;
      case SessionOp::kCheckpoint:
        CheckStatus(manager_->CheckpointAll(), "CheckpointAll");
        break;
      case SessionOp::kRestart:
        Restart();
        break;
      case SessionOp::kHalfClose:
        HalfClose();
        break;
      case SessionOp::kPresetStep:
        PresetStep(payload, flag);
        break;
      case SessionOp::kPresetIngest:
        PresetIngest(payload);
        break;
      case SessionOp::kNumOps:
        break;
    }
  }

  // As the ControlReactor: the first message finds the session and the client. The answer's
  // action, or -1 when the step was refused or ended its episode.
  int Control(const v1::ControlRequest& request, bool leave_pending) {
    if (request.has_session() || control_.session == nullptr) {
      absl::StatusOr<std::shared_ptr<Session>> session = Find(request.session());
      absl::StatusOr<std::string> key = ClientKey("c:", request.client_id());
      if (!session.ok() || !key.ok()) {
        control_ = {};
        return -1;
      }
      control_ = {*session, *key};
    }
    ControlAnswer response;
    absl::Status s = control_.session->Control(control_.key, FromProto(request), &response);
    CheckStatus(s, "Control");
    if (!s.ok()) {
      control_ = {};
      return -1;
    }
    if (response.step != request.step()) Fail("an answer to another step");
    if (!leave_pending) control_.session->LearnPending();
    return response.action;
  }

  // As the IngestReactor: the stream feeds the session of its first batch only.
  void Ingest(const v1::IngestRequest& request) {
    if (ingest_.session == nullptr || request.has_session()) {
      absl::StatusOr<std::shared_ptr<Session>> session = Find(request.session());
      if (!session.ok()) {
        ingest_ = {};
        return;
      }
      if (ingest_.session != nullptr && *session != ingest_.session) {
        ingest_ = {};  // a switch: the stream ends
        return;
      }
      ingest_.session = *session;
    }
    absl::StatusOr<std::string> key = ClientKey("i:", request.client_id());
    if (!key.ok()) {
      ingest_ = {};
      return;
    }
    std::function<void(absl::Status, uint64_t)> done = OnIngested();
    absl::Status s =
        ingest_.session->Ingest(*key, request.sequence(), FromProto(request.transitions()), done);
    CheckStatus(s, "Ingest");
    if (!s.ok()) {
      --callbacks_expected_;  // refused: nothing to commit
      ingest_ = {};
    }
  }

  // A valid step of client `c` of preset session `s`: an episode's start, or the transition
  // from the state answered before under the action answered (or another: the robot's own).
  void PresetStep(absl::string_view payload, bool leave_pending) {
    FuzzInput p(reinterpret_cast<const uint8_t*>(payload.data()), payload.size());
    const std::string name = PresetName(p.Byte());
    const int c = p.Byte() % 2;
    const bool start = p.Bit();
    const int own_action = p.Byte() % 4;
    PresetClient& client = preset_clients_[{name, c}];
    v1::ControlRequest request;
    request.mutable_session()->set_name(name);
    request.set_client_id(absl::StrCat("robot-", c));
    request.set_step(++client.step);
    const double theta = (p.Byte() - 128) / 40.0, omega = (p.Byte() - 128) / 16.0;
    request.add_state(theta);
    request.add_state(omega);
    if (start || client.action < 0) {
      request.set_episode_start(true);
    } else {
      request.mutable_previous_state()->Add(client.state.begin(), client.state.end());
      request.set_previous_action(own_action < 3 ? own_action : client.action);
      request.set_reward(-theta * theta);
      request.set_terminal(p.Byte() % 16 == 0);
    }
    control_ = {};  // each preset step is the first message of a stream
    client.action = Control(request, leave_pending);
    client.state = {theta, omega};
    control_ = {};
  }

  void PresetIngest(absl::string_view payload) {
    FuzzInput p(reinterpret_cast<const uint8_t*>(payload.data()), payload.size());
    const std::string name = PresetName(p.Byte());
    const int c = p.Byte() % 2;
    const int n = 1 + p.Byte() % 16;
    v1::IngestRequest request;
    request.mutable_session()->set_name(name);
    request.set_client_id(absl::StrCat("logger-", c));
    request.set_sequence(++preset_batches_[{name, c}]);
    for (int i = 0; i < n; ++i) {
      v1::Transition* t = request.add_transitions();
      const double theta = (p.Byte() - 128) / 40.0, omega = (p.Byte() - 128) / 16.0;
      t->add_state(theta);
      t->add_state(omega);
      t->set_action(p.Byte() % 3);
      t->set_reward(-theta * theta);
      t->add_next_state(theta + (p.Byte() - 128) / 256.0);
      t->add_next_state(omega * 0.9);
    }
    ingest_ = {};
    Ingest(request);
    ingest_ = {};
  }

  // Queries spread over the session's state box, one per action in turn.
  static v1::PredictRequest Grid(const Session& session) {
    v1::PredictRequest request;
    v1::SessionOptions o;
    o.ParseFromString(session.options());
    for (int q = 0; q < 6; ++q) {
      v1::PredictQuery* query = request.add_queries();
      for (const v1::StateDimension& d : o.state()) {
        query->add_state(d.lower() + (d.upper() - d.lower()) * (q + 0.5) / 6.0);
      }
      query->set_action(o.actions_size() > 0 ? q % o.actions_size() : 0);
    }
    return request;
  }
  static Picture TakePicture(Session& session) {
    Picture p;
    const SessionStats stats = session.Stats();
    p.log_size = stats.logged_transitions;
    p.memory_size = stats.memory_samples;
    absl::StatusOr<std::vector<ForwardAnswer>> predictions =
        session.Predict(FromProto(Grid(session).queries()));
    v1::PredictResponse response;
    for (const ForwardAnswer& answer : predictions.value_or(std::vector<ForwardAnswer>())) {
      dynamem::ToProto(answer, session.state_names(), response.add_predictions());
    }
    p.answers = predictions.ok() ? response.SerializeAsString() : predictions.status().ToString();
    return p;
  }

  void ExportAndCopy(const v1::SessionRef& ref) {
    Drain();
    std::vector<v1::SessionChunk> chunks;
    absl::StatusOr<std::unique_ptr<server::ExportStream>> stream =
        server::ExportStream::Begin(*manager_, FromProto(ref));
    absl::Status s = stream.status();
    for (absl::StatusOr<bool> more = true; s.ok() && *more;) {
      more = (*stream)->Next(&chunks.emplace_back());
      s = more.status();
    }
    CheckStatus(s, "Export");
    if (!s.ok()) return;
    chunks.pop_back();  // the one Next left untouched at the end
    absl::StatusOr<std::shared_ptr<Session>> original = Find(ref);
    if (!original.ok()) Fail("an exported session is gone");
    const std::string copy_name = (*original)->name().substr(0, 100) + "-copy";
    if (manager_->Find(FromProto(Ref(copy_name))).ok()) return;
    chunks[0].mutable_header()->set_name(copy_name);
    server::ImportStream import(manager_.get());
    for (v1::SessionChunk& chunk : chunks) {
      if (absl::Status added = import.Add(std::move(chunk)); !added.ok()) {
        std::fprintf(stderr, "%s\n", added.ToString().c_str());
        Fail("an export does not import");
      }
    }
    absl::StatusOr<std::shared_ptr<Session>> copy = import.Finish();
    if (!copy.ok()) {
      std::fprintf(stderr, "%s\n", copy.status().ToString().c_str());
      Fail("an export does not import");
    }
    Drain();
    if (!(TakePicture(**original) == TakePicture(**copy)))
      Fail("an imported copy answers otherwise");
  }

  // The durable numbers of the clients the presets and the seeds use, and whether every one is
  // also the accepted one (as after a restart).
  static std::string Numberings(Session& session, bool* all_durable) {
    std::string out;
    for (const char* key : {"c:robot-0", "c:robot-1", "c:raw", "i:logger-0", "i:logger-1"}) {
      const Session::Numbering n = session.ClientNumbering(key);
      absl::StrAppend(&out, key, "=", n.durable, " ");
      if (n.last != n.durable) *all_durable = false;
    }
    return out;
  }

  void Restart() {
    Drain();
    std::map<std::string, std::pair<Picture, std::string>> before, after;
    bool durable = true;
    for (const std::shared_ptr<Session>& s : manager_->List()) {
      before[s->name()] = {TakePicture(*s), Numberings(*s, &durable)};
    }
    if (!durable) Fail("a number accepted and flushed is not durable");
    Close();
    Open();
    for (const std::shared_ptr<Session>& s : manager_->List()) {
      after[s->name()] = {TakePicture(*s), Numberings(*s, &durable)};
    }
    if (!durable) Fail("after a restart, a number accepted is not the durable one");
    if (before.size() != after.size()) Fail("a restart lost or added a session");
    for (const auto& [name, picture] : before) {
      if (!after.count(name) || !(after[name].first == picture.first)) {
        std::fprintf(stderr, "session %s\n", name.c_str());
        Fail("a session came back from a restart with another log, memory or answers");
      }
      if (after[name].second != picture.second) {
        std::fprintf(stderr, "session %s: %s before, %s after\n", name.c_str(),
                     picture.second.c_str(), after[name].second.c_str());
        Fail("a session came back from a restart with other client numbers");
      }
    }
    // Episodes in progress are lost; the numbers go on from the store's watermarks.
    for (auto& [key, client] : preset_clients_) client.action = -1;
  }

  // The log against the memory, after everything was learned and committed.
  void Check() {
    for (const std::shared_ptr<Session>& s : manager_->List()) {
      v1::Stats stats;
      ToProto(s->Stats(), &stats);
      v1::SessionOptions options;
      options.ParseFromString(s->options());
      const uint64_t capacity = options.model().capacity();
      if (capacity == 0 && stats.memory_samples() + stats.repeats() != stats.logged_transitions()) {
        std::fprintf(stderr, "%s\n", stats.ShortDebugString().c_str());
        Fail("memory_samples + repeats != logged_transitions");
      }
      if (capacity > 0 && stats.memory_samples() > std::min(capacity, stats.logged_transitions())) {
        Fail("a memory above its capacity or its log");
      }
    }
  }

  const std::string dir_;
  std::unique_ptr<server::Store> store_;
  std::unique_ptr<SessionManager> manager_;
  Stream control_, ingest_;
  // The import in progress: its header and the transitions of its chunks so far.
  std::unique_ptr<server::ImportStream> import_;  // the import in progress (null: none)
  std::map<std::pair<std::string, int>, PresetClient> preset_clients_;
  std::map<std::pair<std::string, int>, uint64_t> preset_batches_;
  int callbacks_expected_ = 0;
  std::atomic<int> callbacks_run_{0};
};

}  // namespace
}  // namespace dynamem::fuzz

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  // Requests that do not parse (strings that are not UTF-8) are skipped, as gRPC refuses them;
  // protobuf's log line for each would drown libFuzzer's.
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace dynamem;
  static const std::string base = std::filesystem::exists("/dev/shm")
                                      ? std::string("/dev/shm")
                                      : std::filesystem::temp_directory_path().string();
  const std::string dir = absl::StrCat(base, "/session_fuzz_", getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  {
    fuzz::FuzzInput in(data, size);
    fuzz::SessionFuzzer(dir).Play(in);
  }
  std::filesystem::remove_all(dir);
  return 0;
}
