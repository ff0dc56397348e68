// The client library against the real dynamemd: Connect's deadline, the ControlLoop's episode
// rules and its resending after the daemon restarts (nothing lost, nothing stored twice), the
// pipelined IngestStream and its deduplication, and the errors of unknown sessions.
#include <chrono>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/cli/train_simulators.h"
#include "client/lib/client.h"
#include "client/lib/request_check.h"
#include "dynamem/v1/version.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/remote_testing.h"

namespace dynamem {
namespace {

using ::dynamem::testing::Dynamemd;
using ::dynamem::testing::FreeLoopbackPort;
using ::testing::HasSubstr;

class ClientLibraryTest : public ::dynamem::testing::RemoteTest {
 protected:
  std::unique_ptr<Client> Connect() const {
    ClientOptions options;
    options.address = daemon_->address();
    absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
    EXPECT_TRUE(client.ok()) << client.status();
    return client.ok() ? *std::move(client) : nullptr;
  }
  // A pendulum session with the ps agent of `dynamem train`.
  static v1::SessionOptions PendulumOptions() {
    const PendulumTask task = *PendulumTask::Create();
    TrainAgent agent;
    agent.kind = AgentKind::kPs;
    return *PendulumSessionOptions(task, agent);
  }
};

TEST_F(ClientLibraryTest, ConnectGivesUpAfterItsTimeoutNamingTheAddress) {
  ClientOptions options;
  options.address = absl::StrCat("127.0.0.1:", FreeLoopbackPort());
  options.timeout = absl::Milliseconds(300);
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(3));
  EXPECT_TRUE(absl::IsUnavailable(client.status())) << client.status();
  EXPECT_THAT(std::string(client.status().message()), HasSubstr(options.address));
  options.timeout = absl::ZeroDuration();
  EXPECT_TRUE(absl::IsInvalidArgument(Client::Connect(options).status()));
}

TEST_F(ClientLibraryTest, GetServerInfoGivesThisBuildsVersionsAndTheUptime) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  absl::StatusOr<v1::ServerInfo> info = client->GetServerInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->version(), v1::kVersion);
  EXPECT_EQ(info->api_package(), "dynamem.v1");
  EXPECT_EQ(info->api_major(), v1::kApiMajor);
  EXPECT_EQ(info->api_minor(), v1::kApiMinor);
  EXPECT_TRUE(info->features().empty());  // plaintext, no tokens, no metrics
  EXPECT_GT(info->uptime_micros(), 0);
  EXPECT_NEAR(static_cast<double>(info->started_unix_micros() + info->uptime_micros()),
              static_cast<double>(absl::ToUnixMicros(absl::Now())), 5e6);
  EXPECT_EQ(VersionMismatch(*info, "a:1"), "");

  v1::ServerInfo newer = *info;
  newer.set_version("9.8.7");
  newer.set_api_minor(v1::kApiMinor + 1);
  EXPECT_EQ(VersionMismatch(newer, "a:1"),
            absl::StrCat("dynamemd at a:1 is 9.8.7 (dynamem.v1 API 1.", v1::kApiMinor + 1,
                         "); this client is ", v1::kVersion, " (API 1.", v1::kApiMinor, ")"));
}

TEST_F(ClientLibraryTest, SessionCallsReturnTheServersStatuses) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("pendulum", PendulumOptions()).ok());
  const absl::Status exists = client->CreateSession("pendulum", PendulumOptions()).status();
  EXPECT_TRUE(absl::IsAlreadyExists(exists));
  EXPECT_EQ(ReasonOf(exists), reason::kSessionExists);
  const absl::Status not_found = client->GetStats(SessionName("nosuch")).status();
  EXPECT_TRUE(absl::IsNotFound(not_found));
  EXPECT_EQ(ReasonOf(not_found), reason::kSessionNotFound);
  v1::SessionOptions bad = PendulumOptions();
  bad.mutable_state(1)->set_upper(-100);
  const absl::Status invalid = client->CreateSession("bad", bad).status();
  EXPECT_TRUE(absl::IsInvalidArgument(invalid)) << invalid;
  // The server's details reach the caller as the status' payloads.
  EXPECT_EQ(FieldOf(invalid), "options.state[1]");
  EXPECT_EQ(ReasonOf(invalid), reason::kInvalidField);
  EXPECT_EQ(RetryDelayOf(invalid), std::nullopt);
  absl::StatusOr<std::vector<v1::Session>> sessions = client->ListSessions();
  ASSERT_TRUE(sessions.ok()) << sessions.status();
  ASSERT_EQ(sessions->size(), 1u);
  EXPECT_EQ((*sessions)[0].name(), "pendulum");
  absl::StatusOr<v1::ActResponse> act = client->Act(SessionName("pendulum"), {M_PI, 0.0}, false);
  ASSERT_TRUE(act.ok()) << act.status();
  EXPECT_EQ(act->q_values_size(), 3);
  EXPECT_TRUE(client->DeleteSession(SessionName("pendulum")).ok());
  EXPECT_TRUE(absl::IsNotFound(client->GetSession(SessionName("pendulum")).status()));
}

// gRPC's server refuses a proto3 string that is not UTF-8 before dynamemd sees it (UNIMPLEMENTED,
// no message; on a stream it looks like the end of the stream): the library says which field.
TEST_F(ClientLibraryTest, StringsThatAreNotUtf8AreRefusedNamingTheField) {
  EXPECT_TRUE(IsUtf8("pendulum, \xCE\xB8 and \xF0\x9F\xA4\x96"));  // theta, a robot emoji
  for (const char* bad : {"\xFF", "\xC0\xAF", "\xE2\x82", "\xED\xA0\x80", "\xF4\x90\x80\x80",
                          "\x80"
                          "abc"}) {
    EXPECT_FALSE(IsUtf8(bad)) << bad;  // stray, overlong, cut, surrogate, past U+10FFFF, stray
  }
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("pendulum", PendulumOptions()).ok());
  const std::string latin1 = "pendel-\xE4";  // "pendel-ä" in Latin-1
  const absl::Status get = client->GetStats(SessionName(latin1)).status();
  EXPECT_TRUE(absl::IsInvalidArgument(get)) << get;
  EXPECT_THAT(std::string(get.message()), HasSubstr("GetStatsRequest.session.name is not UTF-8"));
  const absl::Status create = client->CreateSession(latin1, PendulumOptions()).status();
  EXPECT_THAT(std::string(create.message()), HasSubstr("CreateSessionRequest.name is not UTF-8"));
  ControlLoopOptions options;
  options.client_id = latin1;
  const absl::Status control = client->OpenControl(SessionName("pendulum"), options).status();
  EXPECT_TRUE(absl::IsInvalidArgument(control)) << control;
  EXPECT_THAT(std::string(control.message()), HasSubstr("ControlRequest.client_id is not UTF-8"));
  const absl::Status ingest = client->OpenIngest(SessionName(latin1), "logger").status();
  EXPECT_THAT(std::string(ingest.message()), HasSubstr("IngestRequest.session.name is not UTF-8"));
  // Nothing reached the server: the session is as it was.
  absl::StatusOr<std::vector<v1::Session>> sessions = client->ListSessions();
  ASSERT_TRUE(sessions.ok()) << sessions.status();
  EXPECT_EQ(sessions->size(), 1u);
}

TEST_F(ClientLibraryTest, ControlLoopKeepsToEpisodes) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("loop", PendulumOptions()).ok());
  ControlLoopOptions options;
  EXPECT_TRUE(absl::IsInvalidArgument(client->OpenControl(SessionName("loop"), options).status()));
  options.client_id = "robot";
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
      client->OpenControl(SessionName("loop"), options);
  ASSERT_TRUE(loop.ok()) << loop.status();
  EXPECT_TRUE(absl::IsFailedPrecondition((*loop)->Step(-1.0, {M_PI, 0.0}).status()));
  absl::StatusOr<int> action = (*loop)->Start({M_PI, 0.0});
  ASSERT_TRUE(action.ok()) << action.status();
  EXPECT_GE(*action, 0);
  EXPECT_LT(*action, 3);
  EXPECT_TRUE(absl::IsFailedPrecondition((*loop)->Start({M_PI, 0.0}).status()));
  ASSERT_TRUE((*loop)->Step(-1.0, {3.1, 0.1}).ok());
  ASSERT_TRUE((*loop)->End(-1.0, {3.0, 0.2}, /*terminal=*/false).ok());
  EXPECT_EQ((*loop)->last_step(), 3u);
  EXPECT_EQ((*loop)->last_response().action(), -1);
  // A refused step is dropped: the episode did not begin, and after Reconnect the loop goes on.
  const absl::Status refused = (*loop)->Start({M_PI, 0.0, 1.0}).status();
  EXPECT_TRUE(absl::IsInvalidArgument(refused)) << refused;
  EXPECT_FALSE(IsStreamBreak(refused));
  EXPECT_FALSE((*loop)->in_episode());
  EXPECT_TRUE(absl::IsFailedPrecondition((*loop)->Start({M_PI, 0.0}).status()));
  ASSERT_TRUE((*loop)->Reconnect().ok());
  ASSERT_TRUE((*loop)->Start({M_PI, 0.0}).ok());
  EXPECT_TRUE((*loop)->in_episode());
  EXPECT_TRUE((*loop)->Close().ok());

  // An unknown session: at once when the loop asks where its steps go on (the default), else
  // with the first step.
  EXPECT_TRUE(absl::IsNotFound(client->OpenControl(SessionName("nosuch"), options).status()));
  options.first_step = 1;
  absl::StatusOr<std::unique_ptr<ControlLoop>> unknown =
      client->OpenControl(SessionName("nosuch"), options);
  ASSERT_TRUE(unknown.ok()) << unknown.status();
  EXPECT_TRUE(absl::IsNotFound((*unknown)->Start({M_PI, 0.0}).status()));
}

// Close returns once every step is on disk, and a loop opened again under the same client_id
// (a restarted robot) goes on numbering where the server is: none of its steps is taken for a
// resend, and a kill of the daemon right after a Close loses none.
TEST_F(ClientLibraryTest, ClosedStepsAreDurableAndAReopenedLoopGoesOn) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("arm", PendulumOptions()).ok());
  ControlLoopOptions options;
  options.client_id = "arm-7";
  constexpr int kSteps = 20;
  uint64_t transitions = 0;
  for (int run = 0; run < 2; ++run) {
    SCOPED_TRACE(run);
    std::unique_ptr<ControlLoop> loop = *client->OpenControl(SessionName("arm"), options);
    EXPECT_EQ(loop->last_step(), run * (kSteps + 2u));  // the step before its first
    ASSERT_TRUE(loop->Start({M_PI, 0.0}).ok());
    for (int k = 0; k < kSteps; ++k) {
      ASSERT_TRUE(loop->Step(-1.0, {3.0 - 0.01 * k, 0.1}).ok());
      ++transitions;
    }
    ASSERT_TRUE(loop->End(-1.0, {2.7, 0.2}, /*terminal=*/false).ok());
    ++transitions;
    ASSERT_TRUE(loop->Close().ok());
    EXPECT_EQ(loop->durable_step(), loop->last_step());
    EXPECT_EQ(loop->unacknowledged(), 0u);
    absl::StatusOr<v1::ClientState> state = client->GetClient(SessionName("arm"), "arm-7");
    ASSERT_TRUE(state.ok()) << state.status();
    EXPECT_EQ(state->control_last_step(), loop->last_step());
    EXPECT_EQ(state->control_durable_step(), loop->last_step());
    EXPECT_EQ(state->ingest_last_sequence(), 0u);
  }
  client.reset();  // its connection would die with the daemon
  daemon_->Kill();
  absl::StatusOr<std::unique_ptr<Dynamemd>> restarted = Dynamemd::Start(Dir(), daemon_->port());
  ASSERT_TRUE(restarted.ok()) << restarted.status();
  daemon_ = *std::move(restarted);
  client = Connect();
  ASSERT_NE(client, nullptr);
  absl::StatusOr<v1::Stats> stats = client->GetStats(SessionName("arm"));
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->logged_transitions(), transitions);
  absl::StatusOr<v1::ClientState> state = client->GetClient(SessionName("arm"), "arm-7");
  ASSERT_TRUE(state.ok()) << state.status();
  EXPECT_EQ(state->control_last_step(), 2 * (kSteps + 2u));
  EXPECT_EQ(state->control_durable_step(), 2 * (kSteps + 2u));
  EXPECT_TRUE(absl::IsInvalidArgument(client->GetClient(SessionName("arm"), "").status()));
  EXPECT_TRUE(absl::IsNotFound(client->GetClient(SessionName("nosuch"), "arm-7").status()));
}

// The loop runs on through a restart of the daemon: the steps it had not seen durable are
// resent, and the server's log holds every transition exactly once.
TEST_F(ClientLibraryTest, ControlLoopResendsAfterTheDaemonRestarts) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("robot", PendulumOptions()).ok());
  std::unique_ptr<TrainSimulator> robot = *TrainSimulator::Create(TrainEnv::kPendulum);
  Environment& env = robot->environment();
  std::mt19937_64 rng(1);
  ControlLoopOptions options;
  options.client_id = "arm-1";
  std::unique_ptr<ControlLoop> loop = *client->OpenControl(SessionName("robot"), options);
  int transitions = 0;
  ASSERT_TRUE(env.Reset(rng).ok());
  absl::StatusOr<int> action = loop->Start(env.state());
  ASSERT_TRUE(action.ok()) << action.status();
  for (int step = 0; step < 150; ++step) {
    if (step == 60) {
      EXPECT_EQ(daemon_->Stop(), 0) << daemon_->log();
      absl::StatusOr<std::unique_ptr<Dynamemd>> restarted = Dynamemd::Start(Dir(), daemon_->port());
      ASSERT_TRUE(restarted.ok()) << restarted.status();
      daemon_ = *std::move(restarted);
    }
    const StepOutcome outcome = *env.Step(*action);
    ++transitions;
    if (outcome.ended()) {
      absl::Status end = loop->End(outcome.reward, env.state(), outcome.terminal);
      if (!end.ok()) {
        ASSERT_TRUE(IsStreamBreak(end)) << end;
        ASSERT_TRUE(loop->Reconnect().ok());
      }
      ASSERT_TRUE(env.Reset(rng).ok());
      action = loop->Start(env.state());
    } else {
      action = loop->Step(outcome.reward, env.state());
    }
    if (!action.ok()) {
      ASSERT_TRUE(IsStreamBreak(action.status())) << action.status();
      action = loop->Reconnect();
      ASSERT_TRUE(action.ok()) << action.status();
      ASSERT_GE(*action, 0);
    }
  }
  ASSERT_TRUE(loop->End(-1.0, env.state(), false).ok());
  ++transitions;
  // The watermark comes with the answers: once the commit delay has passed, the next answer
  // covers every step before it.
  const uint64_t ended = loop->last_step();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ASSERT_TRUE(loop->Start(env.state()).ok());
  EXPECT_GE(loop->durable_step(), ended);
  EXPECT_LE(loop->unacknowledged(), 1u);
  ASSERT_TRUE(loop->Close().ok());
  absl::StatusOr<v1::Stats> stats = client->GetStats(SessionName("robot"));
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->logged_transitions(), static_cast<uint64_t>(transitions))
      << stats->DebugString();
}

std::vector<v1::Transition> Batch(int n, double offset) {
  std::vector<v1::Transition> batch(n);
  for (int i = 0; i < n; ++i) {
    v1::Transition& t = batch[i];
    const double theta = -3.0 + 6.0 * i / n, omega = offset + 0.01 * i;
    t.add_state(theta);
    t.add_state(omega);
    t.set_action(i % 3);
    t.set_reward(-theta * theta);
    t.add_next_state(theta + 0.01);
    t.add_next_state(omega - 0.02);
  }
  return batch;
}

TEST_F(ClientLibraryTest, IngestStreamPipelinesAndStoresEachBatchOnce) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("logs", PendulumOptions()).ok());
  {
    std::unique_ptr<IngestStream> ingest = *client->OpenIngest(SessionName("logs"), "logger");
    for (uint64_t seq = 1; seq <= 5; ++seq) {
      ASSERT_TRUE(ingest->Send(seq, Batch(100, seq)).ok());
    }
    EXPECT_TRUE(absl::IsInvalidArgument(ingest->Send(5, Batch(1, 0))));
    ASSERT_TRUE(ingest->WaitDurable(5).ok());
    EXPECT_EQ(ingest->durable_sequence(), 5u);
    ASSERT_TRUE(ingest->Close().ok());
    EXPECT_EQ(ingest->stored(), 500u);
  }
  {
    // Batches 4 and 5 again, as after a crash of the sender: acknowledged, not stored.
    std::unique_ptr<IngestStream> ingest = *client->OpenIngest(SessionName("logs"), "logger");
    ASSERT_TRUE(ingest->Send(4, Batch(100, 4)).ok());
    ASSERT_TRUE(ingest->Send(5, Batch(100, 5)).ok());
    ASSERT_TRUE(ingest->Send(6, Batch(10, 6)).ok());
    ASSERT_TRUE(ingest->Close().ok());
    EXPECT_EQ(ingest->stored(), 10u);
  }
  EXPECT_EQ(client->GetStats(SessionName("logs"))->ingested(), 510u);
  std::unique_ptr<IngestStream> bad = *client->OpenIngest(SessionName("logs"), "bad");
  std::vector<v1::Transition> wrong = Batch(3, 0);
  wrong[1].add_state(1.0);  // three values for two dimensions
  absl::Status status = bad->Send(1, wrong);
  if (status.ok()) status = bad->Close();
  EXPECT_TRUE(absl::IsInvalidArgument(status)) << status;
}

TEST_F(ClientLibraryTest, ExportNamesAPathItCannotWrite) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("s", PendulumOptions()).ok());
  const absl::StatusOr<uint64_t> written =
      client->Export(SessionName("s"), "/nonexistent-folder/s.dynamem");
  EXPECT_FALSE(written.ok());
  EXPECT_THAT(std::string(written.status().message()), HasSubstr("/nonexistent-folder/s.dynamem"));
  EXPECT_TRUE(absl::IsNotFound(client->Export(SessionName("nosuch"), Dir() + "/x").status()));
  EXPECT_FALSE(std::filesystem::exists(Dir() + "/x"));
  EXPECT_FALSE(std::filesystem::exists(Dir() + "/x.tmp"));
}

// An agent state over gRPC's 4 MiB default (30 actions x 20 tilings x 31 x 31 weights, 4.6 MB)
// travels in one export header and back in one import header.
TEST_F(ClientLibraryTest, AnAgentLargerThanGrpcsDefaultMessageExportsAndImports) {
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  v1::SessionOptions options = PendulumOptions();
  options.clear_actions();
  for (int a = 0; a < 30; ++a) options.add_actions()->add_values(-3.0 + 0.2 * a);
  ASSERT_TRUE(client->CreateSession("big", options).ok());
  const std::string path = Dir() + "/big.dynamem";
  const absl::StatusOr<uint64_t> written = client->Export(SessionName("big"), path);
  ASSERT_TRUE(written.ok()) << written.status();
  EXPECT_GT(std::filesystem::file_size(path), uintmax_t{4} << 20);
  const absl::StatusOr<v1::Session> imported = client->Import(path, "big-again");
  ASSERT_TRUE(imported.ok()) << imported.status();
  EXPECT_EQ(imported->options().actions_size(), 30);
}

}  // namespace
}  // namespace dynamem
