// The daemon's limits through its real API (dynamemd on a free loopback port, raw stubs): the
// database file's mode and exclusive lock, the sessions limit on every path that makes a session,
// an allocation that fails leaving nothing behind, the memory budget, the receive limit, the
// streams limit, a robot that vanishes without a FIN, the expiry of idle client ids, the bound
// on planning time and the reads that answer while a long plan runs. Each refusal is checked for
// its code, its reason and its message.
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/lib/grpc_status.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using testing::PendulumSession;
using testing::PendulumStartRequest;
using testing::PendulumStepRequest;
using testing::PendulumTransitions;
using testing::Ref;
using ::testing::UnorderedElementsAre;

// A loopback TCP relay to the daemon for one connection, which Blackhole turns into a robot that
// vanished without a FIN: from then on nothing is forwarded either way, and nothing is closed,
// until the relay is destroyed.
class Relay {
 public:
  explicit Relay(int daemon_port) : daemon_port_(daemon_port) {
    listener_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t length = sizeof(address);
    if (bind(listener_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0 ||
        listen(listener_, 1) != 0 ||
        getsockname(listener_, reinterpret_cast<sockaddr*>(&address), &length) != 0) {
      std::abort();
    }
    port_ = ntohs(address.sin_port);
    thread_ = std::thread([this] { Run(); });
  }
  ~Relay() {
    stop_ = true;
    thread_.join();
    close(listener_);
  }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }
  void Blackhole() { blackhole_ = true; }

 private:
  void Run() {
    pollfd accepting{listener_, POLLIN, 0};
    while (!stop_ && poll(&accepting, 1, 50) == 0) {
    }
    if (stop_) return;
    const int robot = accept(listener_, nullptr, nullptr);
    const int daemon = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    address.sin_port = htons(static_cast<uint16_t>(daemon_port_));
    if (robot < 0 || connect(daemon, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) {
      std::abort();
    }
    pollfd ends[2] = {{robot, POLLIN, 0}, {daemon, POLLIN, 0}};
    char buffer[1 << 14];
    while (!stop_) {
      if (blackhole_ || poll(ends, 2, 50) <= 0) {
        if (blackhole_) absl::SleepFor(absl::Milliseconds(50));
        continue;
      }
      for (int i = 0; i < 2; ++i) {
        if ((ends[i].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
        const ssize_t n = read(ends[i].fd, buffer, sizeof(buffer));
        if (n <= 0) stop_ = true;
        for (ssize_t sent = 0; sent < n;) {
          const ssize_t w = write(ends[1 - i].fd, buffer + sent, static_cast<size_t>(n - sent));
          if (w <= 0) break;
          sent += w;
        }
      }
    }
    close(robot);
    close(daemon);
  }

  const int daemon_port_;
  int listener_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<bool> blackhole_{false};
  std::thread thread_;
};

class LimitsTest : public testing::DaemonTest {
 protected:
  LimitsTest() : DaemonTest("limits_test") {}

  grpc::Status Get(const std::string& name) {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    *request.mutable_session() = Ref(name);
    v1::Session session;
    return stub_->GetSession(&context, request, &session);
  }

  // One batch on a stream of its own, as client "logger": the stream's status.
  grpc::Status IngestBatch(const std::string& name, uint64_t sequence,
                           const std::vector<v1::Transition>& transitions) {
    grpc::ClientContext context;
    auto stream = stub_->Ingest(&context);
    v1::IngestRequest request;
    *request.mutable_session() = Ref(name);
    request.set_client_id("logger");
    request.set_sequence(sequence);
    for (const v1::Transition& t : transitions) *request.add_transitions() = t;
    stream->Write(request);
    stream->WritesDone();
    for (v1::IngestResponse ack; stream->Read(&ack);) {
    }
    return stream->Finish();
  }

  std::vector<std::string> Names() {
    grpc::ClientContext context;
    v1::ListSessionsResponse response;
    EXPECT_TRUE(stub_->ListSessions(&context, v1::ListSessionsRequest(), &response).ok());
    std::vector<std::string> names;
    for (const v1::Session& s : response.sessions()) names.push_back(s.name());
    return names;
  }
};

TEST_F(LimitsTest, TheDatabaseIsTheOwnersOnlyAndASecondDaemonIsRefused) {
  ASSERT_TRUE(Create("p", PendulumSession(v1::ALGORITHM_SARSA)).ok());
  for (const std::string suffix : {"", "-wal", "-shm"}) {
    struct stat st;
    ASSERT_EQ(stat((daemon_->db() + suffix).c_str(), &st), 0) << suffix;
    EXPECT_EQ(st.st_mode & 0777, 0600) << daemon_->db() << suffix;
  }
  absl::StatusOr<std::unique_ptr<testing::Dynamemd>> second = testing::Dynamemd::Start(dir_);
  ASSERT_FALSE(second.ok());
  EXPECT_THAT(second.status().message(), HasSubstr("exited at start"));
  EXPECT_THAT(daemon_->log(), HasSubstr("exclusive lock): refusing to write beside it\n"));
  // The first one serves on, alone with its file.
  ASSERT_TRUE(Create("q", PendulumSession(v1::ALGORITHM_NONE)).ok());
  EXPECT_THAT(Names(), UnorderedElementsAre("p", "q"));
}

TEST_F(LimitsTest, TheSessionsLimitHoldsOnCreateRestoreAndImport) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--max_sessions=2"});
  ASSERT_TRUE(Create("a", PendulumSession(v1::ALGORITHM_NONE)).ok());
  ASSERT_TRUE(Create("b", PendulumSession(v1::ALGORITHM_NONE)).ok());
  {
    grpc::ClientContext context;
    v1::CreateSnapshotRequest request;
    *request.mutable_session() = Ref("a");
    request.set_name("snap");
    v1::Snapshot snapshot;
    ASSERT_TRUE(stub_->CreateSnapshot(&context, request, &snapshot).ok());
  }
  const auto expect_quota = [](const grpc::Status& status) {
    EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr("maximum of 2 sessions (--max_sessions)"));
    EXPECT_EQ(ReasonOf(FromGrpcStatus(status)), reason::kQuotaExceeded);
  };
  expect_quota(Create("c", PendulumSession(v1::ALGORITHM_NONE)));
  {
    grpc::ClientContext context;
    v1::RestoreSnapshotRequest request;
    request.set_snapshot("snap");
    request.set_new_session("c");
    v1::Session session;
    expect_quota(stub_->RestoreSnapshot(&context, request, &session));
  }
  std::vector<v1::SessionChunk> chunks;
  {
    grpc::ClientContext context;
    v1::ExportSessionRequest request;
    *request.mutable_session() = Ref("a");
    auto reader = stub_->ExportSession(&context, request);
    for (v1::SessionChunk chunk; reader->Read(&chunk);) chunks.push_back(chunk);
    ASSERT_TRUE(reader->Finish().ok());
  }
  ASSERT_FALSE(chunks.empty());
  chunks[0].mutable_header()->set_name("c");
  chunks[0].clear_checksum();  // the header was edited
  const auto import = [&] {
    grpc::ClientContext context;
    v1::Session session;
    auto writer = stub_->ImportSession(&context, &session);
    for (const v1::SessionChunk& chunk : chunks) writer->Write(chunk);
    writer->WritesDone();
    return writer->Finish();
  };
  expect_quota(import());
  EXPECT_THAT(Names(), UnorderedElementsAre("a", "b"));
  // A place freed is taken by the next path that asks, and the limit holds after a restart.
  {
    grpc::ClientContext context;
    v1::DeleteSessionRequest request;
    *request.mutable_session() = Ref("b");
    v1::DeleteSessionResponse response;
    ASSERT_TRUE(stub_->DeleteSession(&context, request, &response).ok());
  }
  ASSERT_TRUE(import().ok());
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--max_sessions=2"});
  EXPECT_THAT(Names(), UnorderedElementsAre("a", "c"));
  expect_quota(Create("d", PendulumSession(v1::ALGORITHM_NONE)));
}

// Under an address-space limit set on the running daemon, a session whose weights cannot be
// allocated is refused RESOURCE_EXHAUSTED, and leaves no row: its name is free at once and after
// a restart.
TEST_F(LimitsTest, AFailedAllocationLeavesNoSessionBehind) {
#if defined(__SANITIZE_ADDRESS__)
  // AddressSanitizer's operator new reports an exhausted address space and aborts instead of
  // throwing std::bad_alloc, so the refusal under test cannot happen in that build.
  GTEST_SKIP() << "not under AddressSanitizer (its allocator aborts on exhaustion)";
#endif
  long vm_kib = 0;
  {
    std::ifstream status(absl::StrCat("/proc/", daemon_->pid(), "/status"));
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("VmSize:", 0) == 0) vm_kib = std::stol(line.substr(7));
    }
  }
  ASSERT_GT(vm_kib, 0);
  // Room for the daemon's own growth (thread stacks among it), not for 512 MiB of weights.
  const rlimit limited = {static_cast<rlim_t>(vm_kib + 400 * 1024) * 1024, RLIM_INFINITY};
  ASSERT_EQ(prlimit(daemon_->pid(), RLIMIT_AS, &limited, nullptr), 0);
  v1::SessionOptions big = PendulumSession(v1::ALGORITHM_SARSA);
  big.mutable_agent()->mutable_tile_coding()->set_hash_size((1u << 26) / 3);  // 3 actions
  const grpc::Status refused = Create("big", big);
  const rlimit unlimited = {RLIM_INFINITY, RLIM_INFINITY};
  ASSERT_EQ(prlimit(daemon_->pid(), RLIMIT_AS, &unlimited, nullptr), 0);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_THAT(refused.error_message(), HasSubstr("could not be allocated"));
  EXPECT_EQ(ReasonOf(FromGrpcStatus(refused)), reason::kOutOfMemory);
  EXPECT_EQ(Get("big").error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_TRUE(Names().empty());
  ASSERT_EQ(daemon_->Stop(), 0);
  Start();
  EXPECT_TRUE(Names().empty());
  EXPECT_TRUE(Create("big", PendulumSession(v1::ALGORITHM_SARSA)).ok());
}

// The budget against the sessions' estimates: a create that would pass it is refused, an Ingest
// that would grow a memory once the sessions are at it too, but not one into a full memory.
TEST_F(LimitsTest, TheMemoryBudgetRefusesWhatWouldGrowPastIt) {
  constexpr uint64_t kBudget = 1 << 20;
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({absl::StrCat("--memory_budget_bytes=", kBudget)});
  v1::SessionOptions capped = PendulumSession(v1::ALGORITHM_NONE);
  capped.mutable_model()->set_capacity(100);
  ASSERT_TRUE(Create("capped", capped).ok());
  ASSERT_TRUE(IngestBatch("capped", 1, PendulumTransitions(200, 1)).ok());
  EXPECT_EQ(Stats("capped").memory_samples(), 100u);
  ASSERT_TRUE(Create("open", PendulumSession(v1::ALGORITHM_NONE)).ok());
  grpc::Status refused;
  uint64_t sequence = 0;
  while (refused.ok() && sequence < 100) {
    ++sequence;
    refused = IngestBatch("open", sequence, PendulumTransitions(1000, 10 + sequence));
  }
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_THAT(refused.error_message(), HasSubstr("--memory_budget_bytes"));
  EXPECT_EQ(ReasonOf(FromGrpcStatus(refused)), reason::kMemoryBudgetExceeded);
  const v1::Stats stats = Stats("open");
  EXPECT_EQ(stats.memory_budget_bytes(), kBudget);
  EXPECT_GE(stats.daemon_estimated_bytes(), kBudget);
  EXPECT_EQ(stats.daemon_estimated_bytes(),
            stats.estimated_bytes() + Stats("capped").estimated_bytes());
  // Nothing of the refused batch was learned; the full memory takes batches still.
  EXPECT_EQ(stats.ingested(), 1000 * (sequence - 1));
  EXPECT_TRUE(IngestBatch("capped", 2, PendulumTransitions(200, 2)).ok());
  const grpc::Status create = Create("more", PendulumSession(v1::ALGORITHM_SARSA));
  EXPECT_EQ(create.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << create.error_message();
  EXPECT_EQ(ReasonOf(FromGrpcStatus(create)), reason::kMemoryBudgetExceeded);
  EXPECT_THAT(Names(), UnorderedElementsAre("capped", "open"));
}

// The daemon's peak resident set, KiB (VmHWM).
long PeakResidentKib(int pid) {
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stol(line.substr(6));
  }
  return 0;
}

// Creates of sessions whose weights alone pass the budget are refused from their options, before
// anything is allocated: eight at once leave the daemon's peak resident set where it was, and
// each refusal names the planned estimate (closed form: hash_size x 3 actions x 8 bytes, twice:
// the weights, and once more what a checkpoint of them encodes).
TEST_F(LimitsTest, ACreatePastTheBudgetIsRefusedBeforeItsWeightsAreAllocated) {
  constexpr uint64_t kBudget = 64 << 20;
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({absl::StrCat("--memory_budget_bytes=", kBudget)});
  v1::SessionOptions big = PendulumSession(v1::ALGORITHM_SARSA);
  constexpr uint32_t kHash = (1u << 26) / 3;  // 512 MiB of weights over 3 actions
  big.mutable_agent()->mutable_tile_coding()->set_hash_size(kHash);
  ASSERT_TRUE(Create("warm", PendulumSession(v1::ALGORITHM_NONE)).ok());
  const long peak_before = PeakResidentKib(daemon_->pid());
  ASSERT_GT(peak_before, 0);
  constexpr int kCalls = 8;
  std::vector<grpc::Status> answers(kCalls);
  std::vector<std::thread> threads;
  for (int i = 0; i < kCalls; ++i) {
    threads.emplace_back([&, i] { answers[i] = Create(absl::StrCat("big", i), big); });
  }
  for (std::thread& t : threads) t.join();
  const long grown_kib = PeakResidentKib(daemon_->pid()) - peak_before;
  std::cout << "peak resident set grown by " << grown_kib << " KiB over " << kCalls
            << " refused creates\n";
  EXPECT_LT(grown_kib, 32 * 1024);
  const uint64_t planned = 2 * uint64_t{kHash} * 3 * sizeof(double);
  for (const grpc::Status& refused : answers) {
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << refused.error_message();
    EXPECT_EQ(ReasonOf(FromGrpcStatus(refused)), reason::kMemoryBudgetExceeded);
    EXPECT_THAT(refused.error_message(), HasSubstr(absl::StrCat(" ", planned, " bytes")))
        << "the 'warm' session holds no samples and no weights";
  }
  EXPECT_THAT(Names(), UnorderedElementsAre("warm"));
}

TEST_F(LimitsTest, AMessagePastTheReceiveLimitIsRefused) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--max_receive_message_bytes=1048576"});
  const grpc::Status status =
      Create(std::string(2 << 20, 'n'), PendulumSession(v1::ALGORITHM_NONE));
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  EXPECT_TRUE(Create("p", PendulumSession(v1::ALGORITHM_NONE)).ok());
  EXPECT_THAT(Names(), UnorderedElementsAre("p"));
}

// The default receive limit is 4 MiB: a 3 MiB name is read (and refused for its length), a
// 5 MiB one is not read at all.
TEST_F(LimitsTest, TheDefaultReceiveLimitIsFourMiB) {
  const grpc::Status read = Create(std::string(3 << 20, 'n'), PendulumSession(v1::ALGORITHM_NONE));
  EXPECT_EQ(read.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << read.error_message();
  EXPECT_EQ(FieldOf(FromGrpcStatus(read)), "name");
  const grpc::Status unread =
      Create(std::string(5 << 20, 'n'), PendulumSession(v1::ALGORITHM_NONE));
  EXPECT_EQ(unread.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << unread.error_message();
}

TEST_F(LimitsTest, StreamsPastTheLimitAreRefusedUntilOneEnds) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--max_streams=2"});
  ASSERT_TRUE(Create("p", PendulumSession(v1::ALGORITHM_SARSA)).ok());
  const double state[2] = {3.0, 0.0};
  using Stream = grpc::ClientReaderWriter<v1::ControlRequest, v1::ControlResponse>;
  const auto open = [&](grpc::ClientContext* context, const std::string& client,
                        std::unique_ptr<Stream>* stream) {
    *stream = stub_->Control(context);
    v1::ControlResponse response;
    return (*stream)->Write(PendulumStartRequest("p", client, 1, state)) &&
           (*stream)->Read(&response);
  };
  grpc::ClientContext c1, c2, c3;
  std::unique_ptr<Stream> s1, s2, s3;
  ASSERT_TRUE(open(&c1, "r1", &s1));
  ASSERT_TRUE(open(&c2, "r2", &s2));
  EXPECT_FALSE(open(&c3, "r3", &s3));
  const grpc::Status refused = s3->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_THAT(refused.error_message(), HasSubstr("2 open Control and Ingest streams"));
  EXPECT_EQ(ReasonOf(FromGrpcStatus(refused)), reason::kQuotaExceeded);
  s1->WritesDone();
  ASSERT_TRUE(s1->Finish().ok());
  // The place is free once the daemon has let the first stream go (just after its status).
  std::unique_ptr<grpc::ClientContext> c4;
  std::unique_ptr<Stream> s4;
  bool opened = false;
  for (int attempt = 0; attempt < 50 && !opened; ++attempt) {
    c4 = std::make_unique<grpc::ClientContext>();
    opened = open(c4.get(), "r3", &s4);
    if (!opened) {
      EXPECT_EQ(s4->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
      absl::SleepFor(absl::Milliseconds(20));
    }
  }
  EXPECT_TRUE(opened);
  s2->WritesDone();
  s4->WritesDone();
  EXPECT_TRUE(s2->Finish().ok());
  EXPECT_TRUE(s4->Finish().ok());
}

// A client id idle past --client_ttl_s is forgotten with its watermark, in memory and on disk;
// one whose stream is open is kept however long it idles.
// A robot whose connection goes silent without a FIN (a relay that stops forwarding) loses its
// stream to the keepalive policy: its place under --max_streams and its client id are free again
// within keepalive_time_s + keepalive_timeout_s (and gRPC's ping timer), not held forever.
TEST_F(LimitsTest, ARobotThatVanishesWithoutAFinIsLetGo) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--keepalive_time_s=1", "--keepalive_timeout_s=1", "--max_streams=1"});
  ASSERT_TRUE(Create("p", PendulumSession(v1::ALGORITHM_SARSA)).ok());
  Relay relay(daemon_->port());
  const auto via_relay = grpc::CreateChannel(relay.address(), grpc::InsecureChannelCredentials());
  const auto robot_stub = v1::Dynamem::NewStub(via_relay);
  grpc::ClientContext robot_context;
  auto robot = robot_stub->Control(&robot_context);
  const double state[2] = {3.0, 0.0};
  v1::ControlResponse response;
  ASSERT_TRUE(robot->Write(PendulumStartRequest("p", "robot", 1, state)) && robot->Read(&response));
  relay.Blackhole();
  const auto vanished = std::chrono::steady_clock::now();
  // The robot comes back on a connection of its own, under the same client id.
  const auto come_back = [&](uint64_t step) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    auto stream = stub_->Control(&context);
    v1::ControlResponse answer;
    if (stream->Write(PendulumStartRequest("p", "robot", step, state)) && stream->Read(&answer)) {
      stream->WritesDone();
    }
    return stream->Finish();
  };
  const grpc::Status held = come_back(2);
  EXPECT_EQ(held.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << held.error_message();
  grpc::Status back = held;
  for (uint64_t step = 3;
       !back.ok() && std::chrono::steady_clock::now() - vanished < std::chrono::seconds(15);
       ++step) {
    absl::SleepFor(absl::Milliseconds(200));
    back = come_back(step);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - vanished).count();
  EXPECT_TRUE(back.ok()) << back.error_message() << " after " << seconds << " s";
  robot_context.TryCancel();
  robot->Finish().IgnoreError();
}

TEST_F(LimitsTest, IdleClientIdsExpire) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--client_ttl_s=1"});
  ASSERT_TRUE(Create("p", PendulumSession(v1::ALGORITHM_SARSA)).ok());
  const auto numbering = [&](const std::string& client) {
    grpc::ClientContext context;
    v1::GetClientRequest request;
    *request.mutable_session() = Ref("p");
    request.set_client_id(client);
    v1::ClientState state;
    EXPECT_TRUE(stub_->GetClient(&context, request, &state).ok());
    return std::make_pair(state.ingest_durable_sequence(), state.control_durable_step());
  };
  ASSERT_TRUE(IngestBatch("p", 1, PendulumTransitions(10, 1)).ok());
  EXPECT_EQ(numbering("logger").first, 1u);
  grpc::ClientContext context;
  auto robot = stub_->Control(&context);
  const double state[2] = {3.0, 0.0};
  v1::ControlResponse response;
  ASSERT_TRUE(robot->Write(PendulumStartRequest("p", "robot", 1, state)) && robot->Read(&response));
  absl::SleepFor(absl::Seconds(3.5));
  EXPECT_EQ(numbering("logger").first, 0u);
  EXPECT_EQ(numbering("robot").second, 1u);
  robot->WritesDone();
  ASSERT_TRUE(robot->Finish().ok());
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--client_ttl_s=1"});
  EXPECT_EQ(numbering("logger").first, 0u);
}

TEST_F(LimitsTest, PlanningTimeIsBoundedByTheDaemon) {
  v1::SessionOptions options = PendulumSession(v1::ALGORITHM_DYNA);
  options.mutable_agent()->mutable_planning()->set_time_us(2e6);
  const grpc::Status refused = Create("p", options);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << refused.error_message();
  EXPECT_THAT(refused.error_message(), HasSubstr("--max_planning_time_us"));
  EXPECT_EQ(FieldOf(FromGrpcStatus(refused)), "options.agent.planning.time_us");
  options.mutable_agent()->mutable_planning()->set_time_us(1e6);
  EXPECT_TRUE(Create("p", options).ok());
}

// A plan of 20 s per step gives the session up between its model transitions: GetStats, Predict
// and Act of another client answer while it runs, and SIGTERM stops the daemon without waiting
// the plan out.
TEST_F(LimitsTest, ReadsAndShutdownDoNotWaitForALongPlan) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--max_planning_time_us=30000000"});
  v1::SessionOptions options = PendulumSession(v1::ALGORITHM_DYNA);
  options.mutable_agent()->mutable_planning()->clear_model_steps();  // as many as fit in 20 s
  options.mutable_agent()->mutable_planning()->set_time_us(20e6);
  const grpc::Status created = Create("p", options);
  ASSERT_TRUE(created.ok()) << created.error_code() << created.error_message() << daemon_->log();
  grpc::ClientContext robot_context;
  auto robot = stub_->Control(&robot_context);
  double state[2] = {3.0, 0.0};
  v1::ControlResponse response;
  ASSERT_TRUE(robot->Write(PendulumStartRequest("p", "robot", 1, state)) && robot->Read(&response));
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  // The answer comes before the step's learning, whose plan then runs for 20 s.
  const auto sent = std::chrono::steady_clock::now();
  ASSERT_TRUE(robot->Write(PendulumStepRequest(dynamics, 2, response.action(), state)) &&
              robot->Read(&response));
  absl::SleepFor(absl::Milliseconds(300));
  const auto seconds_since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  };
  const auto deadline = [] { return std::chrono::system_clock::now() + std::chrono::seconds(2); };
  for (int i = 0; i < 3; ++i) {
    grpc::ClientContext context;
    context.set_deadline(deadline());
    v1::GetStatsRequest request;
    *request.mutable_session() = Ref("p");
    v1::Stats stats;
    const grpc::Status status = stub_->GetStats(&context, request, &stats);
    ASSERT_TRUE(status.ok()) << status.error_message();
    // The plan is under way: the step's real update is made, its model updates are coming.
    EXPECT_EQ(stats.real_updates(), 1u);
    EXPECT_GT(stats.discarded() + stats.model_updates(), 0u);
  }
  {
    grpc::ClientContext context;
    context.set_deadline(deadline());
    v1::PredictRequest request;
    *request.mutable_session() = Ref("p");
    v1::PredictQuery* query = request.add_queries();
    query->add_state(3.0);
    query->add_state(0.0);
    query->set_action(1);
    v1::PredictResponse predicted;
    const grpc::Status status = stub_->Predict(&context, request, &predicted);
    ASSERT_TRUE(status.ok()) << status.error_message();
  }
  {
    grpc::ClientContext context;
    context.set_deadline(deadline());
    v1::ActRequest request;
    *request.mutable_session() = Ref("p");
    request.add_state(3.0);
    request.add_state(0.0);
    v1::ActResponse act;
    const grpc::Status status = stub_->Act(&context, request, &act);
    ASSERT_TRUE(status.ok()) << status.error_message();
  }
  EXPECT_LT(seconds_since(sent), 5.0) << "the reads waited for the plan";
  robot_context.TryCancel();
  robot->Finish().IgnoreError();
  const auto stopping = std::chrono::steady_clock::now();
  EXPECT_EQ(daemon_->Stop(), 0) << daemon_->log();
  EXPECT_LT(seconds_since(stopping), 5.0) << "SIGTERM waited for the plan";
}

}  // namespace
}  // namespace dynamem
