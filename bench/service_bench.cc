// service_bench: the daemon's service targets (issue #4) measured side by side in one run, over
// TCP loopback against an in-process gRPC server that hosts DynamemService (SessionManager over
// a Store on a temporary database) and, in the same server, an empty echo ping-pong
// (CallbackGenericService) as the reference of the gRPC build. A plain program printing tables;
// about two minutes.
//
//   service_bench [--dir=DIR] [--rounds=N] [--only=control|restart|history]
//                 [--echo_work_us=US] [--pace_us=US]
//
// --only=control runs section 1 alone, --only=restart section 4, --only=history section 5.
// Section 1 runs its rounds back to back (the client's and the server's threads then compete for
// the 2 cores while the server learns), then half as many paced: the clients wait --pace_us
// (default 500; 0 skips it) between exchanges, as a robot does while it applies an action until its
// next sample.
//
// 1. Control against ping-pong: a prioritized-sweeping session (N_m = 3, memory capacity 5e4)
//    is filled to 5e4 pendulum transitions by Ingest; then N rounds (default 20) alternate 1000
//    echo exchanges of a Control request's size with 10 pendulum episodes of 100 steps from
//    [pi, 0]. Both clients are the same code (one stream, one completion queue polled by the
//    calling thread, a Write and a Read outstanding per exchange), so the ratio is the cost of
//    the step: protobuf, the session and the agent's learning and planning. Each round also runs
//    10 episodes straight into Session::Control (no gRPC) on the same session, which separates
//    the daemon's own cost from the transport's. The same again with the clients paced.
// 2. 16 clients on 16 such sessions, each its own thread, channel and connection: 3 rounds of
//    3 s alternating the echo and Control loops; per-exchange percentiles and total per second.
// 3. Ingest with every ack durable: batches of 500, a window of 8 in flight, counting acked
//    transitions, into a model-only session on a fresh Store per run (kNormal and kFull
//    alternated, 2 runs each), against a plain batched SQLite insert of the same rows
//    (bench/sqlite_reference.h) before and after.
// 4. Restart with a session of 1e6 transitions: Store::Open + SessionManager::Open (every
//    session loaded, kd-tree built) + a server answering GetStats, in process; and the real
//    dynamemd (next to this binary) until it accepts connections; alternated, 3 runs each.
// 5. A model-only session of capacity 2.5e5 after 1, 2 and 4 times that many transitions
//    ingested through the session, checkpointed (which compacts the log) every 5e4 of them and
//    at shutdown: the rows of its log on disk, the file's size, and its restart (Store::Open +
//    SessionManager::Open) beside the restart of the live data alone (H = the capacity), once
//    each.
//
// DIR (default: a new folder under $TMPDIR or /tmp, removed at the end) must be on the disk to
// measure.
#include <grpcpp/create_channel.h>
#include <grpcpp/generic/async_generic_service.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server.h>
#include <grpcpp/server_builder.h>
#include <sqlite3.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "bench/sqlite_reference.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "proto/convert/admin.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/transitions.h"
#include "server/service/dynamem_service.h"
#include "server/session/session_manager.h"
#include "server/store/store.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem::server {
namespace {

using Clock = std::chrono::steady_clock;

constexpr char kEchoMethod[] = "/dynamem.bench.Echo/PingPong";
constexpr int kMemory = 50000;
constexpr int kEpisodeSteps = 100;
constexpr int kBatch = 500;
constexpr int kWindow = 8;
constexpr int kIngestRows = 200000;
constexpr int64_t kRestartRows = 1000000;
constexpr int kClients = 16;
constexpr double kClientSeconds = 3.0;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}
// CPU seconds of every thread of this process, or of the calling thread.
double ProcessCpu() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}
// Context switches (voluntary and not) of every thread of this process so far: where a gRPC
// exchange's time goes when it is not spent computing.
double ProcessSwitches() {
  double switches = 0;
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task")) {
    std::ifstream status(task.path() / "status");
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("voluntary_ctxt_switches:", 0) == 0 ||
          line.rfind("nonvoluntary_ctxt_switches:", 0) == 0) {
        switches += std::atof(line.substr(line.find(':') + 1).c_str());
      }
    }
  }
  return switches;
}
double ThreadCpu() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}
// CPU seconds of the waited-for children (dynamemd).
double ChildrenCpu() {
  rusage u;
  getrusage(RUSAGE_CHILDREN, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}
double Micros(Clock::time_point since) {
  return std::chrono::duration<double, std::micro>(Clock::now() - since).count();
}

void Die(const std::string& what) {
  std::fprintf(stderr, "service_bench: %s\n", what.c_str());
  std::exit(1);
}
void Check(const absl::Status& status, const char* what) {
  if (!status.ok()) Die(absl::StrCat(what, ": ", status.ToString()));
}
void Check(const grpc::Status& status, const char* what) {
  if (!status.ok()) Die(absl::StrCat(what, ": ", status.error_message()));
}

// ---- Session options and data ----

// The pendulum swing-up session of service_test (PS or model only), N_m = 3, its memory bounded.
v1::SessionOptions PendulumSession(v1::Algorithm algorithm, uint64_t capacity) {
  v1::SessionOptions o = testing::PendulumSession(algorithm);
  o.mutable_model()->set_capacity(capacity);
  return o;
}

v1::SessionRef Ref(const std::string& name) {
  v1::SessionRef r;
  r.set_name(name);
  return r;
}

using testing::PendulumTransitions;

std::vector<v1::IngestRequest> Batches(const std::string& session, const std::string& client,
                                       const std::vector<v1::Transition>& transitions) {
  std::vector<v1::IngestRequest> batches;
  for (size_t i = 0; i < transitions.size(); i += kBatch) {
    v1::IngestRequest& r = batches.emplace_back();
    *r.mutable_session() = Ref(session);
    r.set_client_id(client);
    r.set_sequence(batches.size());
    for (size_t j = i; j < std::min(transitions.size(), i + kBatch); ++j) {
      *r.add_transitions() = transitions[j];
    }
  }
  return batches;
}

// ---- Percentiles ----

struct Latency {
  size_t n = 0;
  double p50 = 0, p90 = 0, p99 = 0, max = 0;
};

Latency Percentiles(std::vector<double> us) {
  Latency l;
  if (us.empty()) return l;
  std::sort(us.begin(), us.end());
  auto at = [&](double q) {
    return us[std::min(us.size() - 1, static_cast<size_t>(q * us.size()))];
  };
  l.n = us.size();
  l.p50 = at(0.50);
  l.p90 = at(0.90);
  l.p99 = at(0.99);
  l.max = us.back();
  return l;
}

void PrintLatency(const char* name, const Latency& l) {
  std::printf("  %-34s %8zu  %8.1f  %8.1f  %8.1f  %9.1f\n", name, l.n, l.p50, l.p90, l.p99, l.max);
}

// ---- The server ----

// How long the echo works on each message before answering (--echo_work_us): 0, the bare
// ping-pong of the target; the Control step's own work (Session::Control's p50) tells what of
// the step's cost a handler that busy for as long pays in gRPC alone.
double echo_work_us = 0;
// How long section 1's clients wait between two exchanges: 0 in its first part, --pace_us
// (default 500) in its second.
double pace_us = 0;
double paced_us = 500;

void Pace() {
  if (pace_us > 0) {
    std::this_thread::sleep_for(std::chrono::nanoseconds(static_cast<int64_t>(pace_us * 1000)));
  }
}

// dynamemd's default --commit_delay_ms, which the in-process server uses too (the store's own
// default, 0, commits after every Control step).
constexpr absl::Duration kDaemonCommitDelay = absl::Milliseconds(10);

// The reference: echoes each message of a bidi stream.
class EchoReactor final : public grpc::ServerGenericBidiReactor {
 public:
  EchoReactor() { StartRead(&buffer_); }
  void OnReadDone(bool ok) override {
    if (!ok) return Finish(grpc::Status::OK);
    if (echo_work_us > 0) {
      const Clock::time_point until =
          Clock::now() + std::chrono::nanoseconds(static_cast<int64_t>(echo_work_us * 1000));
      while (Clock::now() < until) {
      }
    }
    StartWrite(&buffer_);
  }
  void OnWriteDone(bool ok) override {
    if (!ok) return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
    StartRead(&buffer_);
  }
  void OnDone() override { delete this; }

 private:
  grpc::ByteBuffer buffer_;
};

class EchoService final : public grpc::CallbackGenericService {
 public:
  grpc::ServerGenericBidiReactor* CreateReactor(
      grpc::GenericCallbackServerContext* context) override {
    if (context->method() != kEchoMethod) return CallbackGenericService::CreateReactor(context);
    return new EchoReactor;
  }
};

// Store, SessionManager, DynamemService and the echo in one gRPC server on 127.0.0.1:port.
struct Server {
  ~Server() {
    if (server != nullptr) {
      server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
      server->Wait();
    }
    server.reset();
    service.reset();
    manager.reset();
    if (store != nullptr) Check(store->Flush(), "Flush");
    store.reset();
  }
  std::string address() const { return absl::StrCat("127.0.0.1:", port); }

  std::unique_ptr<Store> store;
  std::unique_ptr<SessionManager> manager;
  std::unique_ptr<DynamemService> service;
  EchoService echo;
  std::unique_ptr<grpc::Server> server;
  int port = 0;
};

void StartGrpc(Server* s) {
  s->service = std::make_unique<DynamemService>(s->manager.get());
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &s->port);
  builder.RegisterService(s->service.get());
  builder.RegisterCallbackGenericService(&s->echo);
  builder.SetMaxReceiveMessageSize(64 << 20);
  s->server = builder.BuildAndStart();
  if (s->server == nullptr || s->port == 0) Die("cannot start the gRPC server");
}

std::unique_ptr<Server> StartServer(const std::string& path, Durability durability) {
  auto s = std::make_unique<Server>();
  StoreOptions options;
  options.path = path;
  options.durability = durability;
  options.commit_delay = kDaemonCommitDelay;
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options);
  Check(store.status(), "Store::Open");
  s->store = *std::move(store);
  absl::StatusOr<std::unique_ptr<SessionManager>> manager =
      SessionManager::Open(s->store.get(), {});
  Check(manager.status(), "SessionManager::Open");
  s->manager = *std::move(manager);
  StartGrpc(s.get());
  return s;
}

// A channel of its own TCP connection (gRPC would otherwise share one between channels).
std::shared_ptr<grpc::Channel> Connect(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  args.SetMaxReceiveMessageSize(64 << 20);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

void CreateSession(v1::Dynamem::Stub* stub, const std::string& name,
                   const v1::SessionOptions& options) {
  grpc::ClientContext context;
  v1::CreateSessionRequest request;
  request.set_name(name);
  *request.mutable_options() = options;
  v1::Session session;
  Check(stub->CreateSession(&context, request, &session), "CreateSession");
}

v1::Stats GetStats(v1::Dynamem::Stub* stub, const std::string& name) {
  grpc::ClientContext context;
  v1::GetStatsRequest request;
  *request.mutable_session() = Ref(name);
  v1::Stats stats;
  Check(stub->GetStats(&context, request, &stats), "GetStats");
  return stats;
}

// ---- Clients ----

// One bidi stream driven through a completion queue that the calling thread polls: the Control
// client and the echo client are this same code.
template <typename W, typename R>
class Exchanger {
 public:
  using Stream = grpc::ClientAsyncReaderWriter<W, R>;
  template <typename Prepare>
  explicit Exchanger(Prepare prepare) {
    stream_ = prepare(&context_, &cq_);
    if (stream_ == nullptr) Die("PrepareCall failed");
    stream_->StartCall(this);
    Await(1);
  }
  ~Exchanger() {
    cq_.Shutdown();
    void* tag;
    bool ok;
    while (cq_.Next(&tag, &ok)) {
    }
  }
  // Sends `w` and waits for the answer.
  void Exchange(const W& w, R* r) {
    stream_->Write(w, this);
    stream_->Read(r, this);
    Await(2);
  }
  void Finish() {
    stream_->WritesDone(this);
    Await(1);
    grpc::Status status;
    stream_->Finish(&status, this);
    Await(1);
    Check(status, "stream Finish");
  }

 private:
  void Await(int events) {
    for (int i = 0; i < events; ++i) {
      void* tag;
      bool ok = false;
      if (!cq_.Next(&tag, &ok) || !ok) Die("stream broke");
    }
  }
  grpc::ClientContext context_;
  grpc::CompletionQueue cq_;
  std::unique_ptr<Stream> stream_;
};

// The ping-pong: `bytes` of payload each way per exchange.
class EchoClient {
 public:
  EchoClient(const std::shared_ptr<grpc::Channel>& channel, size_t bytes)
      : stub_(channel), exchanger_([&](grpc::ClientContext* c, grpc::CompletionQueue* cq) {
          return stub_.PrepareCall(c, kEchoMethod, cq);
        }) {
    const std::string payload(bytes, 'x');
    grpc::Slice slice(payload);
    request_ = grpc::ByteBuffer(&slice, 1);
  }
  ~EchoClient() { exchanger_.Finish(); }
  // `n` exchanges, each one's latency (us) appended to `us`.
  void Run(int n, std::vector<double>* us) {
    for (int i = 0; i < n; ++i) {
      Pace();
      const Clock::time_point start = Clock::now();
      exchanger_.Exchange(request_, &response_);
      us->push_back(Micros(start));
      if (response_.Length() != request_.Length()) Die("echo: wrong length");
    }
  }

 private:
  grpc::GenericStub stub_;
  Exchanger<grpc::ByteBuffer, grpc::ByteBuffer> exchanger_;
  grpc::ByteBuffer request_, response_;
};

// A pendulum control loop, as service_test's: each observation carries previous_state and
// previous_action; episodes of kEpisodeSteps from [pi, 0], truncated. `exchange` sends a request
// and waits for its answer: over a Control stream, or straight into Session::Control.
class PendulumLoop {
 public:
  using Exchange = std::function<void(const v1::ControlRequest&, v1::ControlResponse*)>;
  PendulumLoop(Exchange exchange, std::string session, std::string client)
      : exchange_(std::move(exchange)),
        session_(std::move(session)),
        client_(std::move(client)),
        dynamics_(*PendulumDynamics::Create({})) {}

  // One episode; the latency (us) of each of its learning steps (not of the start) goes to `us`.
  void Episode(std::vector<double>* us) {
    double state[2] = {M_PI, 0.0};
    // The first message of the stream names the session and the client.
    v1::ControlRequest request =
        testing::PendulumStartRequest(step_ == 0 ? session_ : "", client_, step_ + 1, state);
    ++step_;
    v1::ControlResponse response;
    exchange_(request, &response);
    for (int k = 0; k < kEpisodeSteps; ++k) {
      if (response.action() < 0) Die("Control answered no action mid-episode");
      request = testing::PendulumStepRequest(dynamics_, ++step_, response.action(), state);
      request.set_truncated(k + 1 == kEpisodeSteps);
      Pace();
      const Clock::time_point start = Clock::now();
      exchange_(request, &response);
      us->push_back(Micros(start));
      if (response.step() != step_) Die("Control answered another step");
    }
  }
  // The wire size of a mid-episode request.
  static size_t TypicalRequestBytes() {
    v1::ControlRequest r;
    r.set_step(12345);
    r.add_previous_state(2.5);
    r.add_previous_state(-7.25);
    r.set_previous_action(2);
    r.set_reward(-31.2);
    r.add_state(2.3);
    r.add_state(-7.5);
    return r.ByteSizeLong();
  }

 private:
  const Exchange exchange_;
  const std::string session_, client_;
  const PendulumDynamics dynamics_;
  uint64_t step_ = 0;
};

// The loop over one Control stream.
class ControlClient {
 public:
  ControlClient(const std::shared_ptr<grpc::Channel>& channel, std::string session,
                std::string client)
      : stub_(v1::Dynamem::NewStub(channel)),
        exchanger_([&](grpc::ClientContext* c, grpc::CompletionQueue* cq) {
          return stub_->PrepareAsyncControl(c, cq);
        }),
        loop_([this](const v1::ControlRequest& request,
                     v1::ControlResponse* response) { exchanger_.Exchange(request, response); },
              std::move(session), std::move(client)) {}
  ~ControlClient() { exchanger_.Finish(); }
  void Episode(std::vector<double>* us) { loop_.Episode(us); }

 private:
  std::unique_ptr<v1::Dynamem::Stub> stub_;
  Exchanger<v1::ControlRequest, v1::ControlResponse> exchanger_;
  PendulumLoop loop_;
};

// Acked (durable) transitions per second of sending `batches` on one Ingest stream with at most
// `window` batches unacknowledged. `stored` gets the transitions the acks reported.
double IngestRate(v1::Dynamem::Stub* stub, const std::vector<v1::IngestRequest>& batches,
                  int window, uint64_t* stored) {
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::IngestRequest, v1::IngestResponse>> stream =
      stub->Ingest(&context);
  std::mutex mu;
  std::condition_variable room;
  int in_flight = 0;
  *stored = 0;
  const Clock::time_point start = Clock::now();
  std::thread writer([&] {
    for (const v1::IngestRequest& batch : batches) {
      {
        std::unique_lock<std::mutex> lock(mu);
        room.wait(lock, [&] { return in_flight < window; });
        ++in_flight;
      }
      if (!stream->Write(batch)) break;
    }
    stream->WritesDone();
  });
  for (v1::IngestResponse ack; stream->Read(&ack);) {
    *stored += ack.stored();
    std::lock_guard<std::mutex> lock(mu);
    --in_flight;
    room.notify_one();
  }
  const double seconds = Seconds(start);
  writer.join();
  Check(stream->Finish(), "Ingest");
  return *stored / seconds;
}

// ---- The parts ----

void ControlVersusPingPong(Server* server, int rounds) {
  auto channel = Connect(server->address());
  auto stub = v1::Dynamem::NewStub(channel);
  CreateSession(stub.get(), "ps", PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING, kMemory));
  uint64_t stored = 0;
  const double fill = IngestRate(
      stub.get(), Batches("ps", "filler", PendulumTransitions(kMemory, 1)), kWindow, &stored);
  const v1::Stats filled = GetStats(stub.get(), "ps");
  std::printf("\n1. Control (PS, N_m = 3, memory %llu) against an echo ping-pong, one client\n",
              static_cast<unsigned long long>(filled.memory_samples()));
  std::printf("  filled by Ingest: %llu transitions at %.0f /s (the PS agent learns from each)\n",
              static_cast<unsigned long long>(stored), fill);

  const size_t bytes = PendulumLoop::TypicalRequestBytes();
  EchoClient echo(channel, bytes);
  ControlClient control(channel, "ps", "robot");
  // The same steps without gRPC: straight into the session (the answer, then the learning and
  // the store's append, as the Control handler does), to tell the daemon's own cost from the
  // transport's.
  absl::StatusOr<std::shared_ptr<Session>> session = server->manager->Find(FromProto(Ref("ps")));
  Check(session.status(), "Find");
  PendulumLoop direct(
      [&](const v1::ControlRequest& request, v1::ControlResponse* response) {
        ControlAnswer answer;
        Check((*session)->Control("c:direct", FromProto(request), &answer), "Session::Control");
        ToProto(answer, response);
        (*session)->LearnPending();
      },
      "ps", "direct");
  std::vector<double> echo_us, control_us, direct_us, scratch;
  // Warm-up: the agent learns some episodes, both streams are connected and hot.
  for (int e = 0; e < 30; ++e) control.Episode(&scratch);
  for (int e = 0; e < 10; ++e) direct.Episode(&scratch);
  echo.Run(1000, &scratch);
  // Back to back, then paced as a robot's loop is (the learning of a step then overlaps the
  // client's wait, as it overlaps the robot's own step).
  const auto measure = [&](double pace, int round_count) {
    pace_us = pace;
    echo_us.clear();
    control_us.clear();
    direct_us.clear();
    const v1::Stats before = GetStats(stub.get(), "ps");
    std::vector<double> round_ratio;
    double echo_cpu = 0, control_cpu = 0, echo_switches = 0, control_switches = 0;
    const Clock::time_point start = Clock::now();
    for (int r = 0; r < round_count; ++r) {
      std::vector<double> e_us, c_us;
      double cpu = ProcessCpu(), switches = ProcessSwitches();
      echo.Run(1000, &e_us);
      echo_cpu += ProcessCpu() - cpu;
      echo_switches += ProcessSwitches() - switches;
      cpu = ProcessCpu();
      switches = ProcessSwitches();
      for (int e = 0; e < 10; ++e) control.Episode(&c_us);
      control_cpu += ProcessCpu() - cpu;
      control_switches += ProcessSwitches() - switches;
      for (int e = 0; e < 10; ++e) direct.Episode(&direct_us);
      round_ratio.push_back(Percentiles(c_us).p50 / Percentiles(e_us).p50);
      echo_us.insert(echo_us.end(), e_us.begin(), e_us.end());
      control_us.insert(control_us.end(), c_us.begin(), c_us.end());
    }
    const double seconds = Seconds(start);
    const v1::Stats after = GetStats(stub.get(), "ps");
    const Latency e = Percentiles(echo_us), c = Percentiles(control_us);
    std::sort(round_ratio.begin(), round_ratio.end());
    const std::string how =
        pace_us > 0 ? absl::StrCat("paced, the clients waiting ", pace_us, " us between exchanges")
                    : "back to back";
    std::printf(
        "\n  %s: %d rounds alternating 1000 echo exchanges (%zu bytes each way, the echo "
        "working %.1f us on each) with 10 episodes of %d steps; %.1f s\n",
        how.c_str(), round_count, bytes, echo_work_us, kEpisodeSteps, seconds);
    std::printf("  %-34s %8s  %8s  %8s  %8s  %9s   (us per exchange)\n", "", "n", "p50", "p90",
                "p99", "max");
    PrintLatency("echo ping-pong", e);
    PrintLatency("Control step", c);
    PrintLatency("Session::Control, no gRPC", Percentiles(direct_us));
    std::printf(
        "  Control / echo: p50 %.2fx (per round: min %.2f, median %.2f, max %.2f), p90 "
        "%.2fx, p99 %.2fx\n",
        c.p50 / e.p50, round_ratio.front(), round_ratio[round_ratio.size() / 2], round_ratio.back(),
        c.p90 / e.p90, c.p99 / e.p99);
    std::printf(
        "  CPU of the whole process (client and server threads) per exchange: echo %.1f us, "
        "Control %.1f us (%.2fx)\n",
        1e6 * echo_cpu / e.n, 1e6 * control_cpu / c.n, (control_cpu / c.n) / (echo_cpu / e.n));
    std::printf("  context switches of the whole process per exchange: echo %.2f, Control %.2f\n",
                echo_switches / e.n, control_switches / c.n);
    const double steps = after.steps() - before.steps();
    std::printf(
        "  server side during the rounds: %.0f steps, %.2f model updates and %.2f discarded "
        "per step; agent time per step (Stats.mean_step_us, all steps so far) %.1f us, max "
        "%.0f us; memory %llu\n",
        steps, (after.model_updates() - before.model_updates()) / steps,
        (after.discarded() - before.discarded()) / steps, after.mean_step_us(), after.max_step_us(),
        static_cast<unsigned long long>(after.memory_samples()));
  };
  measure(0, rounds);
  if (paced_us > 0) measure(paced_us, std::max(1, rounds / 2));
}

void SixteenClients(Server* server) {
  auto admin = v1::Dynamem::NewStub(Connect(server->address()));
  const std::vector<v1::Transition> fill = PendulumTransitions(kMemory, 2);
  const Clock::time_point fill_start = Clock::now();
  for (int c = 0; c < kClients; ++c) {
    const std::string name = absl::StrCat("ps", c);
    CreateSession(admin.get(), name, PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING, kMemory));
    uint64_t stored = 0;
    IngestRate(admin.get(), Batches(name, "filler", fill), kWindow, &stored);
  }
  std::printf(
      "\n2. %d clients on %d PS sessions (each filled to %d by Ingest, %.1f s for all), "
      "each its own thread and connection; 3 rounds of %.0f s per contender, alternated\n",
      kClients, kClients, kMemory, Seconds(fill_start), kClientSeconds);

  struct Result {
    std::vector<double> us;
    double per_second = 0;
  };
  // All clients of one contender for kClientSeconds; returns their latencies and total rate.
  auto run = [&](bool control) {
    std::vector<std::vector<double>> us(kClients);
    std::atomic<int> ready{0};
    std::atomic<bool> go{false};
    std::vector<std::thread> threads;
    Clock::time_point start;
    for (int c = 0; c < kClients; ++c) {
      threads.emplace_back([&, c] {
        auto channel = Connect(server->address());
        std::unique_ptr<ControlClient> cc;
        std::unique_ptr<EchoClient> ec;
        std::vector<double> scratch;
        if (control) {
          cc = std::make_unique<ControlClient>(channel, absl::StrCat("ps", c), "robot");
          cc->Episode(&scratch);  // connected and warm
        } else {
          ec = std::make_unique<EchoClient>(channel, PendulumLoop::TypicalRequestBytes());
          ec->Run(100, &scratch);
        }
        ++ready;
        while (!go.load()) std::this_thread::yield();
        while (Seconds(start) < kClientSeconds) {
          if (control) {
            cc->Episode(&us[c]);
          } else {
            ec->Run(kEpisodeSteps, &us[c]);
          }
        }
      });
    }
    while (ready.load() < kClients) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    start = Clock::now();
    go = true;
    for (std::thread& t : threads) t.join();
    const double seconds = Seconds(start);
    Result result;
    for (const auto& u : us) result.us.insert(result.us.end(), u.begin(), u.end());
    result.per_second = result.us.size() / seconds;
    return result;
  };
  Result echo, control;
  std::vector<double> echo_rates, control_rates;
  for (int r = 0; r < 3; ++r) {
    Result e = run(false);
    Result c = run(true);
    echo_rates.push_back(e.per_second);
    control_rates.push_back(c.per_second);
    echo.us.insert(echo.us.end(), e.us.begin(), e.us.end());
    control.us.insert(control.us.end(), c.us.begin(), c.us.end());
  }
  std::printf("  %-34s %8s  %8s  %8s  %8s  %9s   (us per exchange)  total per second, rounds\n", "",
              "n", "p50", "p90", "p99", "max");
  auto line = [](const char* name, const Latency& l, const std::vector<double>& rates) {
    std::printf("  %-34s %8zu  %8.1f  %8.1f  %8.1f  %9.1f   %6.0f %6.0f %6.0f\n", name, l.n, l.p50,
                l.p90, l.p99, l.max, rates[0], rates[1], rates[2]);
  };
  line("16 echo ping-pong clients", Percentiles(echo.us), echo_rates);
  line("16 Control clients (steps)", Percentiles(control.us), control_rates);
}

void IngestThroughput(const std::string& dir) {
  const std::vector<v1::Transition> transitions = PendulumTransitions(kIngestRows, 3);
  std::vector<Transition> rows;
  rows.reserve(transitions.size());
  for (const v1::Transition& t : transitions) rows.push_back(FromProto(t));
  const std::vector<v1::IngestRequest> batches = Batches("model", "logger", transitions);
  const std::string ref_path = dir + "/reference.db";

  std::printf(
      "\n3. Ingest, every ack durable: %d transitions in batches of %d, window %d, into a "
      "model-only session (unbounded memory) on a fresh Store (commit_delay 10 ms)\n",
      kIngestRows, kBatch, kWindow);
  const double ref_before = bench::ReferenceInsert(ref_path, rows, /*rowid=*/false);
  const double ref_full_before = bench::ReferenceInsert(ref_path, rows, false, /*full=*/true);
  std::vector<double> normal, full;
  double normal_cpu = 0, full_cpu = 0;  // us of process CPU per transition, mean of the runs
  for (int r = 0; r < 2; ++r) {
    for (Durability durability : {Durability::kNormal, Durability::kFull}) {
      const std::string path =
          absl::StrCat(dir, "/ingest", r, durability == Durability::kFull ? "f" : "n", ".db");
      std::unique_ptr<Server> server = StartServer(path, durability);
      auto stub = v1::Dynamem::NewStub(Connect(server->address()));
      CreateSession(stub.get(), "model", PendulumSession(v1::ALGORITHM_NONE, 0));
      uint64_t stored = 0;
      const double cpu = ProcessCpu();
      const double rate = IngestRate(stub.get(), batches, kWindow, &stored);
      (durability == Durability::kFull ? full_cpu : normal_cpu) +=
          1e6 * (ProcessCpu() - cpu) / kIngestRows / 2;
      if (stored != static_cast<uint64_t>(kIngestRows)) Die("Ingest: not every row acked");
      (durability == Durability::kFull ? full : normal).push_back(rate);
    }
  }
  const double ref_after = bench::ReferenceInsert(ref_path, rows, false);
  const double ref_full_after = bench::ReferenceInsert(ref_path, rows, false, true);
  const double reference = (ref_before + ref_after) / 2;
  const double reference_full = (ref_full_before + ref_full_after) / 2;
  std::printf("  %-44s %9.0f %9.0f  transitions/s   %.2fx the reference\n",
              "Ingest, Durability::kNormal (runs 1, 2)", normal[0], normal[1],
              (normal[0] + normal[1]) / 2 / reference);
  std::printf("  %-44s %9.0f %9.0f  transitions/s   %.2fx the reference\n",
              "Ingest, Durability::kFull (runs 1, 2)", full[0], full[1],
              (full[0] + full[1]) / 2 / reference);
  std::printf("  process CPU (client and server) per transition: kNormal %.2f us, kFull %.2f us\n",
              normal_cpu, full_cpu);
  std::printf("  %-44s %9.0f %9.0f  rows/s (before, after)\n",
              "reference: plain SQLite, 1000 rows/txn, NORMAL", ref_before, ref_after);
  std::printf("  %-44s %9.0f %9.0f  rows/s (before, after); kFull / it: %.2fx\n",
              "reference: plain SQLite, 1000 rows/txn, FULL", ref_full_before, ref_full_after,
              (full[0] + full[1]) / 2 / reference_full);
}

void Restart(const std::string& dir) {
  const std::string path = dir + "/dynamem.db";  // where testing::Dynamemd looks
  {  // The session through the manager (its options as the daemon stores them), its log direct.
    StoreOptions options;
    options.path = path;
    options.commit_delay = absl::ZeroDuration();
    std::unique_ptr<Store> store = *Store::Open(options);
    int64_t id = 0;
    {
      std::unique_ptr<SessionManager> manager = *SessionManager::Open(store.get(), {});
      v1::CreateSessionRequest request;
      request.set_name("big");
      *request.mutable_options() = PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING, 0);
      absl::StatusOr<std::shared_ptr<Session>> session = manager->Create(FromProto(request));
      Check(session.status(), "Create");
      id = (*session)->id();
    }
    for (int64_t first = 0; first < kRestartRows; first += 10000) {
      std::vector<Transition> batch;
      for (const v1::Transition& t : PendulumTransitions(10000, 100 + first)) {
        batch.push_back(FromProto(t));
      }
      store->Append(id, "", 0, std::move(batch), nullptr);
    }
    Check(store->Flush(), "Flush");
  }
  std::printf(
      "\n4. Restart with one PS session of %lld transitions (random pendulum states; "
      "page cache warm), 3 runs each, alternated\n",
      static_cast<long long>(kRestartRows));
  std::printf("  %-58s %8s %8s %8s\n", "", "run 1", "run 2", "run 3");
  std::vector<double> store_open, manager_open, manager_cpu, answer, total, daemon_serving,
      daemon_answer, daemon_cpu;
  uint64_t memory = 0, daemon_memory = 0;
  for (int r = 0; r < 3; ++r) {
    {
      const Clock::time_point start = Clock::now();
      auto server = std::make_unique<Server>();
      StoreOptions options;
      options.path = path;
      server->store = *Store::Open(options);
      store_open.push_back(Seconds(start));
      Clock::time_point t = Clock::now();
      const double cpu = ThreadCpu();
      absl::StatusOr<std::unique_ptr<SessionManager>> manager =
          SessionManager::Open(server->store.get(), {});
      manager_cpu.push_back(ThreadCpu() - cpu);
      Check(manager.status(), "SessionManager::Open");
      server->manager = *std::move(manager);
      manager_open.push_back(Seconds(t));
      t = Clock::now();
      StartGrpc(server.get());
      auto stub = v1::Dynamem::NewStub(Connect(server->address()));
      memory = GetStats(stub.get(), "big").memory_samples();
      answer.push_back(Seconds(t));
      total.push_back(Seconds(start));
    }
    {
      const double cpu = ChildrenCpu();
      const Clock::time_point start = Clock::now();
      absl::StatusOr<std::unique_ptr<testing::Dynamemd>> started = testing::Dynamemd::Start(dir);
      Check(started.status(), "dynamemd");
      testing::Dynamemd& daemon = **started;
      daemon_serving.push_back(Seconds(start));
      auto stub = v1::Dynamem::NewStub(Connect(daemon.address()));
      daemon_memory = GetStats(stub.get(), "big").memory_samples();
      daemon_answer.push_back(Seconds(start));
      if (daemon.Stop() != 0) Die("dynamemd did not exit 0");
      daemon_cpu.push_back(ChildrenCpu() - cpu);
    }
  }
  auto line = [](const char* name, const std::vector<double>& s) {
    std::printf("  %-58s %7.3fs %7.3fs %7.3fs\n", name, s[0], s[1], s[2]);
  };
  line("in process: Store::Open", store_open);
  line("in process: SessionManager::Open (replay, kd-tree, agent)", manager_open);
  line("in process: SessionManager::Open, CPU of its thread", manager_cpu);
  line("in process: gRPC server started, first GetStats answered", answer);
  line("in process: total until it serves", total);
  line("dynamemd: exec until it accepts connections", daemon_serving);
  line("dynamemd: exec until the first GetStats answer", daemon_answer);
  line("dynamemd: CPU of the whole run (start, answer, SIGTERM, exit)", daemon_cpu);
  std::printf("  memory after the restart: %llu in process, %llu in dynamemd\n",
              static_cast<unsigned long long>(memory),
              static_cast<unsigned long long>(daemon_memory));
}

// 5. A session with a capacity: the log rows it keeps on disk and its restart time after one,
// two and four times its capacity ingested. A bounded restart keeps both flat: the ratio to the
// restart of the live data alone (H = the capacity) stays about 1.
constexpr int64_t kBoundedCapacity = 250000;
constexpr int64_t kBoundedCheckpointRows = 50000;

void BoundedRestart(const std::string& dir) {
  std::printf(
      "\n5. Restart of a model-only session of capacity %lld after H transitions ingested, "
      "checkpointed every %lld (Store::Open + SessionManager::Open, page cache warm)\n",
      static_cast<long long>(kBoundedCapacity), static_cast<long long>(kBoundedCheckpointRows));
  std::printf("  %12s %14s %12s %10s %14s %18s\n", "H", "rows on disk", "file MiB", "restart",
              "memory", "restart / live's");
  double live_seconds = 0;
  for (const int64_t multiple : {1, 2, 4}) {
    const std::string path = absl::StrCat(dir, "/bounded-", multiple, ".db");
    const int64_t rows = multiple * kBoundedCapacity;
    {
      StoreOptions options;
      options.path = path;
      std::unique_ptr<Store> store = *Store::Open(options);
      std::unique_ptr<SessionManager> manager = *SessionManager::Open(store.get(), {});
      v1::CreateSessionRequest request;
      request.set_name("bounded");
      *request.mutable_options() = PendulumSession(v1::ALGORITHM_NONE, 0);
      request.mutable_options()->mutable_model()->set_capacity(kBoundedCapacity);
      absl::StatusOr<std::shared_ptr<Session>> session = manager->Create(FromProto(request));
      Check(session.status(), "Create");
      for (int64_t first = 0; first < rows; first += 10000) {
        std::vector<Transition> batch;
        for (const v1::Transition& t : PendulumTransitions(10000, 100 + first)) {
          batch.push_back(FromProto(t));
        }
        Check((*session)->Ingest("i:bench", first / 10000 + 1, std::move(batch),
                                 [](absl::Status s, uint64_t) { Check(s, "Ingest"); }),
              "Ingest");
        // The daemon's checkpoint interval, in transitions of this ingest's rate.
        if ((first + 10000) % kBoundedCheckpointRows == 0) {
          Check(manager->CheckpointAll(), "CheckpointAll");
        }
      }
      Check(store->Flush(), "Flush");
      Check(manager->CheckpointAll(), "CheckpointAll");  // as dynamemd does at shutdown
    }
    sqlite3* db = nullptr;
    sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
    sqlite3_stmt* count = nullptr;
    sqlite3_prepare_v2(db, "SELECT count(*) FROM transitions", -1, &count, nullptr);
    const int64_t on_disk = sqlite3_step(count) == SQLITE_ROW ? sqlite3_column_int64(count, 0) : -1;
    sqlite3_finalize(count);
    sqlite3_close(db);
    const Clock::time_point start = Clock::now();
    StoreOptions options;
    options.path = path;
    std::unique_ptr<Store> store = *Store::Open(options);
    absl::StatusOr<std::unique_ptr<SessionManager>> manager = SessionManager::Open(store.get(), {});
    Check(manager.status(), "SessionManager::Open");
    const double seconds = Seconds(start);
    if (multiple == 1) live_seconds = seconds;
    const uint64_t memory = (*manager)->List().front()->Stats().memory_samples;
    std::error_code error;
    const double mib = static_cast<double>(std::filesystem::file_size(path, error)) / (1 << 20);
    std::printf("  %12lld %14lld %12.1f %9.3fs %14llu %18.2f\n", static_cast<long long>(rows),
                static_cast<long long>(on_disk), mib, seconds,
                static_cast<unsigned long long>(memory), seconds / live_seconds);
  }
}

int Run(int argc, char** argv) {
  std::string dir;
  int rounds = 20;
  std::string only;  // "", "control" (section 1), "restart" (section 4) or "history" (5)
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("--dir=", 0) == 0) {
      dir = arg.substr(6);
    } else if (arg.rfind("--rounds=", 0) == 0) {
      rounds = std::max(1, std::atoi(arg.c_str() + 9));
    } else if (arg.rfind("--echo_work_us=", 0) == 0) {
      echo_work_us = std::max(0.0, std::atof(arg.c_str() + 15));
    } else if (arg.rfind("--pace_us=", 0) == 0) {
      paced_us = std::max(0.0, std::atof(arg.c_str() + 10));
    } else if (arg == "--only=restart" || arg == "--only=control" || arg == "--only=history") {
      only = arg.substr(7);
    } else {
      Die(absl::StrCat(
          "unknown argument ", arg,
          "; usage: service_bench [--dir=DIR] [--rounds=N] [--only=control|restart|history] "
          "[--echo_work_us=US] [--pace_us=US]"));
    }
  }
  bool remove_dir = false;
  if (dir.empty()) {
    const char* tmp = std::getenv("TMPDIR");
    std::string templ = absl::StrCat(tmp ? tmp : "/tmp", "/service_bench_XXXXXX");
    if (mkdtemp(templ.data()) == nullptr) Die("mkdtemp");
    dir = templ;
    remove_dir = true;
  }
  double load[3] = {0, 0, 0};
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3) load[0] = -1;
    std::fclose(f);
  }
  std::printf(
      "service_bench --dir=%s --rounds=%d  (gRPC %s, SQLite %s, %u cores, load average "
      "%.2f %.2f %.2f at the start)\n",
      dir.c_str(), rounds, grpc::Version().c_str(), sqlite3_libversion(),
      std::thread::hardware_concurrency(), load[0], load[1], load[2]);
  const Clock::time_point start = Clock::now();
  if (only.empty() || only == "control") {
    std::unique_ptr<Server> server = StartServer(dir + "/service.db", Durability::kNormal);
    ControlVersusPingPong(server.get(), rounds);
    if (only.empty()) SixteenClients(server.get());
  }
  if (only.empty()) IngestThroughput(dir);
  if (only.empty() || only == "restart") Restart(dir);
  if (only.empty() || only == "history") BoundedRestart(dir);
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3) load[0] = -1;
    std::fclose(f);
  }
  std::printf("\n%.0f s in all; load average %.2f %.2f %.2f at the end\n", Seconds(start), load[0],
              load[1], load[2]);
  if (remove_dir) std::filesystem::remove_all(dir);
  return 0;
}

}  // namespace
}  // namespace dynamem::server

int main(int argc, char** argv) { return dynamem::server::Run(argc, argv); }
