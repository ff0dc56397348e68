// Authentication, authorization and TLS of the real dynamemd: a daemon on 127.0.0.1 with a
// token file, a throw-away CA's certificate and (for mutual TLS) a client CA, driven through
// the client library. Every RPC against every kind of caller (no token, an unknown one, each
// role), session patterns, the filtered lists, SIGHUP reloads, the refusal to serve beyond
// loopback without credentials, and what stays open (health) or closed (reflection).
#include "server/service/auth.h"

#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/lib/client.h"
#include "gmock/gmock.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/security/credentials.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/files.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/run_dynamem.h"
#include "tests/testing/test_dir.h"
#include "tests/testing/tls_material.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::UnorderedElementsAre;

constexpr char kAdmin[] = "admin-token-0123456789";
constexpr char kWriter[] = "write-token-0123456789";
constexpr char kReader[] = "read-token-0123456789";
constexpr char kLab[] = "lab-token-0123456789";  // write on lab-*, read on shared
constexpr char kUnknown[] = "unknown-token-0123456789";
constexpr char kLabAdmin[] = "labadmin-token-0123456789";  // admin on lab-* only

constexpr char kTokens[] =
    "# the test's tokens\n"
    "admin-token-0123456789\n"
    "\n"
    "write-token-0123456789 write\n"
    "read-token-0123456789  read\n"
    "lab-token-0123456789 write lab-*\n"
    "lab-token-0123456789 read shared,sh?red2\n"
    "labadmin-token-0123456789 admin lab-*\n";

void Write(const std::string& path, const std::string& text) {
  std::ofstream file(path, std::ios::trunc);
  file << text;
}

class AuthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    unsetenv("DYNAMEM_TOKEN");  // "no token" must mean none
    dir_ = testing::TestDir("auth_test");
    absl::StatusOr<testing::TlsMaterial> tls = testing::MakeTlsMaterial(dir_);
    ASSERT_TRUE(tls.ok()) << tls.status();
    tls_ = *tls;
    tokens_ = dir_ + "/tokens";
    Write(tokens_, kTokens);
  }
  void TearDown() override {
    daemon_.reset();
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  void Start(std::vector<std::string> extra = {}) {
    std::vector<std::string> flags = {"--auth_tokens",  tokens_,     "--tls_cert",
                                      tls_.server_cert, "--tls_key", tls_.server_key};
    flags.insert(flags.end(), extra.begin(), extra.end());
    absl::StatusOr<std::unique_ptr<testing::Dynamemd>> daemon =
        testing::Dynamemd::Start(dir_, 0, flags);
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    daemon_ = *std::move(daemon);
  }

  // A client of the daemon over TLS with `token` ("" none; DYNAMEM_TOKEN is unset in tests).
  std::unique_ptr<Client> Connect(const std::string& token, bool client_cert = false) {
    ClientOptions options;
    options.address = daemon_->address();
    options.timeout = absl::Seconds(10);
    options.token = token;
    options.tls_ca = tls_.ca;
    if (client_cert) {
      options.tls_cert = tls_.client_cert;
      options.tls_key = tls_.client_key;
    }
    absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
    EXPECT_TRUE(client.ok()) << client.status();
    return client.ok() ? *std::move(client) : nullptr;
  }

  // A generic unary call (a service without a generated stub here) of `method` with the
  // serialized `request`, over TLS.
  grpc::Status GenericCall(const std::string& method, const std::string& request,
                           std::string* response) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = testing::Slurp(tls_.ca);
    grpc::GenericStub generic(grpc::CreateChannel(daemon_->address(), grpc::SslCredentials(ssl)));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::CompletionQueue cq;
    grpc::Slice slice(request);
    grpc::ByteBuffer in(&slice, 1), out;
    std::unique_ptr<grpc::GenericClientAsyncResponseReader> call =
        generic.PrepareUnaryCall(&context, method, in, &cq);
    call->StartCall();
    grpc::Status status;
    int tag = 0;
    call->Finish(&out, &status, &tag);
    void* got = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq.Next(&got, &ok));
    std::vector<grpc::Slice> slices;
    if (status.ok() && out.Dump(&slices).ok()) {
      for (const grpc::Slice& s : slices) {
        response->append(reinterpret_cast<const char*>(s.begin()), s.size());
      }
    }
    return status;
  }

  // Waits up to 10 s for `text` in the daemon's log.
  bool LogSays(const std::string& text) {
    for (int i = 0; i < 500; ++i) {
      if (daemon_->log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  std::string dir_;
  testing::TlsMaterial tls_;
  std::string tokens_;
  std::unique_ptr<testing::Dynamemd> daemon_;
};

v1::SessionOptions Pendulum() { return testing::PendulumSession(v1::ALGORITHM_SARSA); }

// What a call did, as one code.
absl::StatusCode CodeOf(const absl::Status& status) { return status.code(); }
template <typename T>
absl::StatusCode CodeOf(const absl::StatusOr<T>& result) {
  return result.status().code();
}

// Each RPC as the client library makes it, on the fixtures of the role table: the session
// `s-ROLE` and its snapshot `snap-ROLE` (made by the admin), an export file of it.
struct Rpc {
  const char* name;
  absl::StatusCode (*call)(const Client& client, const std::string& role, const std::string& dir);
};

absl::StatusCode RunControl(const Client& client, const std::string& role, const std::string&) {
  ControlLoopOptions options;
  options.client_id = "robot";
  options.first_step = 1;  // no GetClient first: Control alone
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
      client.OpenControl(SessionName("s-" + role), options);
  if (!loop.ok()) return loop.status().code();
  const double state[2] = {3.1, 0.0};
  absl::StatusOr<int> action = (*loop)->Start(state);
  if (!action.ok()) return action.status().code();
  return (*loop)->Close().code();
}

absl::StatusCode RunIngest(const Client& client, const std::string& role, const std::string&) {
  absl::StatusOr<std::unique_ptr<IngestStream>> stream =
      client.OpenIngest(SessionName("s-" + role), "logger");
  if (!stream.ok()) return stream.status().code();
  if (absl::Status s = (*stream)->Send(1, testing::PendulumTransitions(3, 1)); !s.ok()) {
    return s.code();
  }
  return (*stream)->Close().code();
}

const Rpc kRpcs[] = {
    {"GetSession", [](const Client& c, const std::string& r,
                      const std::string&) { return CodeOf(c.GetSession(SessionName("s-" + r))); }},
    {"ListSessions", [](const Client& c, const std::string&,
                        const std::string&) { return CodeOf(c.ListSessions()); }},
    {"Act",
     [](const Client& c, const std::string& r, const std::string&) {
       const double state[2] = {0.5, 0.0};
       return CodeOf(c.Act(SessionName("s-" + r), state, false));
     }},
    {"Predict",
     [](const Client& c, const std::string& r, const std::string&) {
       v1::PredictQuery query;
       query.add_state(0.5);
       query.add_state(0.0);
       return CodeOf(c.Predict(SessionName("s-" + r), {query}));
     }},
    {"LeadIn",
     [](const Client& c, const std::string& r, const std::string&) {
       const double target[2] = {0.0, 0.0};
       return CodeOf(c.LeadIn(SessionName("s-" + r), target));
     }},
    {"GetStats", [](const Client& c, const std::string& r,
                    const std::string&) { return CodeOf(c.GetStats(SessionName("s-" + r))); }},
    {"GetClient",
     [](const Client& c, const std::string& r, const std::string&) {
       return CodeOf(c.GetClient(SessionName("s-" + r), "robot"));
     }},
    {"ListSnapshots", [](const Client& c, const std::string&,
                         const std::string&) { return CodeOf(c.ListSnapshots()); }},
    {"Control", RunControl},
    {"Ingest", RunIngest},
    {"CreateSession",
     [](const Client& c, const std::string& r, const std::string&) {
       return CodeOf(c.CreateSession("new-" + r, Pendulum()));
     }},
    {"CreateSnapshot",
     [](const Client& c, const std::string& r, const std::string&) {
       return CodeOf(c.CreateSnapshot(SessionName("s-" + r), "taken-" + r));
     }},
    {"ExportSession",
     [](const Client& c, const std::string& r, const std::string& dir) {
       return CodeOf(c.Export(SessionName("s-" + r), dir + "/out-" + r + ".dynamem"));
     }},
    {"ImportSession",
     [](const Client& c, const std::string& r, const std::string& dir) {
       return CodeOf(c.Import(dir + "/in.dynamem", "imported-" + r));
     }},
    {"BackupDatabase",
     [](const Client& c, const std::string& r, const std::string& dir) {
       return CodeOf(c.Backup(dir + "/backup-" + r + ".db"));
     }},
    {"RestoreSnapshot",
     [](const Client& c, const std::string& r, const std::string&) {
       return CodeOf(c.RestoreSnapshot("snap-" + r, "restored-" + r));
     }},
    {"DeleteSnapshot", [](const Client& c, const std::string& r,
                          const std::string&) { return CodeOf(c.DeleteSnapshot("snap-" + r)); }},
    {"RepairSession",
     [](const Client& c, const std::string& r, const std::string&) {
       return CodeOf(c.RepairSession(SessionName("s-" + r)));
     }},
    {"DeleteSession",
     [](const Client& c, const std::string& r, const std::string&) {
       return CodeOf(c.DeleteSession(SessionName("s-" + r)));
     }},
    {"GetServerInfo", [](const Client& c, const std::string&,
                         const std::string&) { return CodeOf(c.GetServerInfo()); }},
    {"GetReplica", [](const Client& c, const std::string&,
                      const std::string&) { return CodeOf(c.GetReplica()); }},
    {"SetReplica",
     [](const Client& c, const std::string&, const std::string&) {
       v1::Replica only;  // the place the daemon has: one replica of one
       only.set_count(1);
       return CodeOf(c.SetReplica(only));
     }},
};

constexpr absl::StatusCode kOk = absl::StatusCode::kOk;
constexpr absl::StatusCode kUnauth = absl::StatusCode::kUnauthenticated;
constexpr absl::StatusCode kDenied = absl::StatusCode::kPermissionDenied;

// The expected code of each RPC (in kRpcs' order) for each caller.
struct Row {
  const char* rpc;
  absl::StatusCode none, unknown, read, write, admin;
};
const Row kTable[] = {
    {"GetSession", kUnauth, kUnauth, kOk, kOk, kOk},
    {"ListSessions", kUnauth, kUnauth, kOk, kOk, kOk},
    {"Act", kUnauth, kUnauth, kOk, kOk, kOk},
    {"Predict", kUnauth, kUnauth, kOk, kOk, kOk},
    {"LeadIn", kUnauth, kUnauth, kOk, kOk, kOk},
    {"GetStats", kUnauth, kUnauth, kOk, kOk, kOk},
    {"GetClient", kUnauth, kUnauth, kOk, kOk, kOk},
    {"ListSnapshots", kUnauth, kUnauth, kOk, kOk, kOk},
    {"Control", kUnauth, kUnauth, kDenied, kOk, kOk},
    {"Ingest", kUnauth, kUnauth, kDenied, kOk, kOk},
    {"CreateSession", kUnauth, kUnauth, kDenied, kOk, kOk},
    {"CreateSnapshot", kUnauth, kUnauth, kDenied, kOk, kOk},
    {"ExportSession", kUnauth, kUnauth, kDenied, kDenied, kOk},
    {"ImportSession", kUnauth, kUnauth, kDenied, kDenied, kOk},
    {"BackupDatabase", kUnauth, kUnauth, kDenied, kDenied, kOk},
    {"RestoreSnapshot", kUnauth, kUnauth, kDenied, kDenied, kOk},
    {"DeleteSnapshot", kUnauth, kUnauth, kDenied, kDenied, kOk},
    // Admin passes the check: the session is sound, so there is nothing to repair.
    {"RepairSession", kUnauth, kUnauth, kDenied, kDenied, absl::StatusCode::kFailedPrecondition},
    {"DeleteSession", kUnauth, kUnauth, kDenied, kDenied, kOk},
    {"GetServerInfo", kUnauth, kUnauth, kOk, kOk, kOk},
    {"GetReplica", kUnauth, kUnauth, kOk, kOk, kOk},
    {"SetReplica", kUnauth, kUnauth, kDenied, kDenied, kOk},
};

TEST_F(AuthTest, EveryRpcForEveryRoleGivesTheCodeOfTheTable) {
  Start();
  const std::unique_ptr<Client> admin = Connect(kAdmin);
  ASSERT_NE(admin, nullptr);
  const std::vector<std::pair<std::string, std::string>> callers = {{"none", ""},
                                                                    {"unknown", kUnknown},
                                                                    {"read", kReader},
                                                                    {"write", kWriter},
                                                                    {"admin", kAdmin}};
  // Each caller gets a session and a snapshot of its own, so that what one deletes or replaces
  // does not change what the next one finds.
  for (const auto& [role, token] : callers) {
    ASSERT_TRUE(admin->CreateSession("s-" + role, Pendulum()).ok());
    ASSERT_TRUE(admin->CreateSnapshot(SessionName("s-" + role), "snap-" + role).ok());
  }
  ASSERT_TRUE(admin->Export(SessionName("s-admin"), dir_ + "/in.dynamem").ok());

  ASSERT_EQ(std::size(kTable), std::size(kRpcs));
  ASSERT_EQ(std::size(kRpcs), static_cast<size_t>(server::kMethodCount));
  for (const auto& [role, token] : callers) {
    const std::unique_ptr<Client> client = Connect(token);
    ASSERT_NE(client, nullptr);
    for (size_t i = 0; i < std::size(kRpcs); ++i) {
      const Row& row = kTable[i];
      ASSERT_STREQ(row.rpc, kRpcs[i].name);
      const absl::StatusCode expected = role == "none"      ? row.none
                                        : role == "unknown" ? row.unknown
                                        : role == "read"    ? row.read
                                        : role == "write"   ? row.write
                                                            : row.admin;
      EXPECT_EQ(kRpcs[i].call(*client, role, dir_), expected) << row.rpc << " as " << role;
    }
  }
}

// A backup holds every session: the admin role on some of them is not enough.
TEST_F(AuthTest, ABackupNeedsTheAdminRoleOnEverySession) {
  Start();
  const std::unique_ptr<Client> lab_admin = Connect(kLabAdmin);
  ASSERT_NE(lab_admin, nullptr);
  const absl::Status denied = lab_admin->Backup(dir_ + "/backup.db").status();
  EXPECT_EQ(denied.code(), absl::StatusCode::kPermissionDenied) << denied;
  EXPECT_EQ(ReasonOf(denied), reason::kRoleRequired);
  EXPECT_THAT(std::string(denied.message()), HasSubstr("'admin' on every session"));
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/backup.db"));
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/backup.db.tmp"));
}

// The replica's place decides which sessions it serves: a token that is admin on some sessions
// cannot move the others away.
TEST_F(AuthTest, SetReplicaNeedsTheAdminRoleOnEverySession) {
  Start();
  const std::unique_ptr<Client> lab_admin = Connect(kLabAdmin);
  ASSERT_NE(lab_admin, nullptr);
  v1::Replica half;
  half.set_count(2);
  half.set_index(1);
  const absl::Status denied = lab_admin->SetReplica(half).status();
  EXPECT_EQ(denied.code(), absl::StatusCode::kPermissionDenied) << denied;
  EXPECT_EQ(ReasonOf(denied), reason::kRoleRequired);
  EXPECT_THAT(std::string(denied.message()), HasSubstr("'admin' on every session"));
  const absl::StatusOr<v1::Replica> place = lab_admin->GetReplica();
  ASSERT_TRUE(place.ok()) << place.status();
  EXPECT_EQ(place->count(), 1);  // unchanged
}

TEST_F(AuthTest, RefusalsSayWhyWithAReason) {
  Start();
  const std::unique_ptr<Client> none = Connect("");
  const std::unique_ptr<Client> unknown = Connect(kUnknown);
  const std::unique_ptr<Client> reader = Connect(kReader);
  const absl::Status missing = none->ListSessions().status();
  EXPECT_EQ(missing.code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(ReasonOf(missing), reason::kMissingToken);
  const absl::Status wrong = unknown->ListSessions().status();
  EXPECT_EQ(wrong.code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(ReasonOf(wrong), reason::kUnknownToken);
  EXPECT_THAT(std::string(wrong.message()), Not(HasSubstr(kUnknown)));
  const absl::Status denied = reader->DeleteSession(SessionName("any"));
  EXPECT_EQ(denied.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(ReasonOf(denied), reason::kRoleRequired);
  EXPECT_THAT(std::string(denied.message()), HasSubstr("DeleteSession needs the role 'admin'"));
  // No token is ever logged.
  EXPECT_THAT(daemon_->log(), Not(HasSubstr("token-0123456789")));
}

TEST_F(AuthTest, SessionPatternsLimitATokenToItsSessions) {
  Start();
  const std::unique_ptr<Client> admin = Connect(kAdmin);
  const std::unique_ptr<Client> lab = Connect(kLab);
  for (const char* name : {"lab-1", "lab-2", "shared", "prod"}) {
    ASSERT_TRUE(admin->CreateSession(name, Pendulum()).ok());
  }
  const absl::StatusOr<v1::Session> prod = admin->GetSession(SessionName("prod"));
  ASSERT_TRUE(prod.ok());
  ASSERT_TRUE(admin->CreateSnapshot(SessionName("prod"), "prod-snap").ok());
  ASSERT_TRUE(admin->CreateSnapshot(SessionName("lab-1"), "lab-snap").ok());

  // Write on lab-*: a new lab session, its snapshots; read on shared only.
  EXPECT_TRUE(lab->CreateSession("lab-3", Pendulum()).ok());
  EXPECT_TRUE(lab->CreateSnapshot(SessionName("lab-1"), "lab-snap-2").ok());
  EXPECT_TRUE(lab->GetStats(SessionName("shared")).ok());
  const absl::Status other = lab->CreateSession("prod-2", Pendulum()).status();
  EXPECT_EQ(other.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(other.message()),
              HasSubstr("needs the role 'write' on session 'prod-2'"));
  const absl::Status write_shared = lab->CreateSnapshot(SessionName("shared"), "x").status();
  EXPECT_EQ(write_shared.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(write_shared.message()), HasSubstr("'shared'"));
  // By id, the session's name is what the patterns match.
  const absl::Status by_id = lab->GetStats(SessionId(prod->id())).status();
  EXPECT_EQ(by_id.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(by_id.message()), HasSubstr("'prod'"));
  // A Control stream into prod is refused at its first message.
  ControlLoopOptions options;
  options.client_id = "r";
  options.first_step = 1;
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
      lab->OpenControl(SessionName("prod"), options);
  ASSERT_TRUE(loop.ok());
  const double state[2] = {0.0, 0.0};
  EXPECT_EQ((*loop)->Start(state).status().code(), absl::StatusCode::kPermissionDenied);
  // An unknown session within the patterns: NOT_FOUND, as for anyone.
  EXPECT_EQ(lab->GetStats(SessionName("lab-none")).status().code(), absl::StatusCode::kNotFound);

  // The lists hold what the token may read.
  absl::StatusOr<std::vector<v1::Session>> sessions = lab->ListSessions();
  ASSERT_TRUE(sessions.ok());
  std::vector<std::string> names;
  for (const v1::Session& s : *sessions) names.push_back(s.name());
  EXPECT_THAT(names, UnorderedElementsAre("lab-1", "lab-2", "lab-3", "shared"));
  absl::StatusOr<std::vector<v1::Snapshot>> snapshots = lab->ListSnapshots();
  ASSERT_TRUE(snapshots.ok());
  std::vector<std::string> snapshot_names;
  for (const v1::Snapshot& s : *snapshots) snapshot_names.push_back(s.name());
  EXPECT_THAT(snapshot_names, UnorderedElementsAre("lab-snap", "lab-snap-2"));
  absl::StatusOr<std::vector<v1::Session>> all = admin->ListSessions();
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 5u);
}

TEST_F(AuthTest, SighupReloadsTheTokensAndABrokenFileKeepsTheOldOnes) {
  Start();
  const std::unique_ptr<Client> reader = Connect(kReader);
  constexpr char kFresh[] = "fresh-token-0123456789";
  Write(tokens_, absl::StrCat(kTokens, kFresh, " read\n"));
  daemon_->Hangup();
  ASSERT_TRUE(LogSays("tokens_reloaded tokens=6 ")) << daemon_->log();
  const std::unique_ptr<Client> fresh = Connect(kFresh);
  EXPECT_TRUE(fresh->ListSessions().ok());

  // A broken file: one line on stderr, and the rules in force stay.
  Write(tokens_, "admin-token-0123456789\nread-token-0123456789 reader\n");
  daemon_->Hangup();
  ASSERT_TRUE(LogSays("tokens_reload_failed ")) << daemon_->log();
  EXPECT_THAT(daemon_->log(), HasSubstr("line 2: role 'reader' is not read, write or admin"));
  EXPECT_TRUE(fresh->ListSessions().ok());
  EXPECT_TRUE(reader->ListSessions().ok());

  // A good file again: a removed token is refused at once, on a connection already open.
  Write(tokens_, absl::StrCat(kAdmin, "\n"));
  daemon_->Hangup();
  ASSERT_TRUE(LogSays("tokens_reloaded tokens=1 ")) << daemon_->log();
  EXPECT_EQ(reader->ListSessions().status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_TRUE(daemon_->Running());
  EXPECT_EQ(daemon_->Stop(), 0);
}

TEST_F(AuthTest, ControlLoopKeepsItsTokenAcrossAReconnect) {
  Start();
  const std::unique_ptr<Client> writer = Connect(kWriter);
  ASSERT_TRUE(writer->CreateSession("p", Pendulum()).ok());
  ControlLoopOptions options;
  options.client_id = "robot";
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
      writer->OpenControl(SessionName("p"), options);
  ASSERT_TRUE(loop.ok()) << loop.status();
  const double state[2] = {3.1, 0.0};
  ASSERT_TRUE((*loop)->Start(state).ok());
  ASSERT_TRUE((*loop)->Reconnect().ok());
  ASSERT_TRUE((*loop)->Step(-1.0, state).ok());
  EXPECT_TRUE((*loop)->Close().ok());
}

TEST_F(AuthTest, TheCliTakesTheTokenAndTlsFlags) {
  Start();
  Write(dir_ + "/token", absl::StrCat("  ", kWriter, "\n"));
  const std::string server = absl::StrCat("--server ", daemon_->address(), " --tls_ca ", tls_.ca);
  testing::RunResult created = testing::RunDynamem(
      dir_, absl::StrCat("train --env pendulum --algo sarsa --trials 2 --session lab-cli --out ",
                         dir_, "/train ", server, " --token_file ", dir_, "/token"));
  EXPECT_EQ(created.exit_code, 0) << created.err;
  testing::RunResult listed = testing::RunDynamem(
      dir_, absl::StrCat("sessions ", server, " --token ", kReader, " --tls_cert ",
                         tls_.client_cert, " --tls_key ", tls_.client_key));
  EXPECT_EQ(listed.exit_code, 0) << listed.err;
  EXPECT_THAT(listed.out, HasSubstr("lab-cli"));
  setenv("DYNAMEM_TOKEN", kReader, 1);
  testing::RunResult denied = testing::RunDynamem(
      dir_, absl::StrCat("snapshot create --session lab-cli --name s ", server));
  unsetenv("DYNAMEM_TOKEN");
  EXPECT_EQ(denied.exit_code, 2);
  EXPECT_THAT(denied.err, HasSubstr("needs the role 'write'"));
  testing::RunResult none =
      testing::RunDynamem(dir_, absl::StrCat("stats --session lab-cli ", server));
  EXPECT_EQ(none.exit_code, 2);
  EXPECT_THAT(none.err, HasSubstr("no token"));
}

TEST_F(AuthTest, MutualTlsRefusesAClientWithoutACertificate) {
  Start({"--tls_client_ca", tls_.ca});
  EXPECT_THAT(daemon_->log(), HasSubstr("mutual TLS"));
  ClientOptions options;
  options.address = daemon_->address();
  options.timeout = absl::Seconds(2);
  options.token = kAdmin;
  options.tls_ca = tls_.ca;
  const absl::StatusOr<std::unique_ptr<Client>> without = Client::Connect(options);
  EXPECT_EQ(without.status().code(), absl::StatusCode::kUnavailable);
  const std::unique_ptr<Client> with = Connect(kAdmin, /*client_cert=*/true);
  ASSERT_NE(with, nullptr);
  EXPECT_TRUE(with->ListSessions().ok());
}

TEST_F(AuthTest, ARenewedCertificateIsServedWithoutARestart) {
  Start();
  const std::unique_ptr<Client> before = Connect(kAdmin);
  ASSERT_NE(before, nullptr);
  // The renewal, from another CA, renamed over the files in use (the key first).
  std::filesystem::copy_file(tls_.other_server_key, dir_ + "/new.key");
  std::filesystem::copy_file(tls_.other_server_cert, dir_ + "/new.pem");
  std::filesystem::rename(dir_ + "/new.key", tls_.server_key);
  std::filesystem::rename(dir_ + "/new.pem", tls_.server_cert);
  daemon_->Hangup();
  ASSERT_TRUE(LogSays("tls_reloaded ")) << daemon_->log();
  ClientOptions options;
  options.address = daemon_->address();
  options.timeout = absl::Seconds(1);
  options.token = kAdmin;
  options.tls_ca = tls_.other_ca;
  bool renewed = false;
  for (int i = 0; i < 10 && !renewed; ++i) renewed = Client::Connect(options).ok();
  EXPECT_TRUE(renewed) << "no handshake with the renewed certificate within 10 s";
  // A broken certificate file is reported on SIGHUP, and never served: the pair in use stays,
  // also after gRPC's next look at the files.
  Write(tls_.server_cert, "not a certificate\n");
  daemon_->Hangup();
  ASSERT_TRUE(LogSays("tls_reload_failed cause=\"--tls_cert")) << daemon_->log();
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  EXPECT_TRUE(Client::Connect(options).ok());
}

TEST_F(AuthTest, AClientRefusesADaemonOfAnotherCa) {
  Start();
  ClientOptions options;
  options.address = daemon_->address();
  options.timeout = absl::Seconds(2);
  options.token = kAdmin;
  options.tls_ca = tls_.other_ca;
  EXPECT_EQ(Client::Connect(options).status().code(), absl::StatusCode::kUnavailable);
}

TEST_F(AuthTest, HealthStaysOpenAndReflectionIsOffUnlessAskedFor) {
  Start();
  std::string health;
  const grpc::Status checked = GenericCall("/grpc.health.v1.Health/Check", "", &health);
  EXPECT_TRUE(checked.ok()) << checked.error_message();
  EXPECT_EQ(health, std::string("\x08\x01", 2));  // SERVING, without a token
  std::string listed;
  const std::string list_services("\x3a\x00", 2);
  EXPECT_EQ(GenericCall("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
                        list_services, &listed)
                .error_code(),
            grpc::StatusCode::UNIMPLEMENTED);

  daemon_.reset();
  Start({"--reflection"});
  EXPECT_TRUE(GenericCall("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
                          list_services, &listed)
                  .ok());
  EXPECT_THAT(listed, HasSubstr("dynamem.v1.Dynamem"));
}

// Runs dynamemd with `flags` until it exits (it must refuse to start): its exit status and
// its output.
std::pair<int, std::string> RunRefused(const std::string& dir, const std::string& flags) {
  const std::string out = dir + "/refused.log";
  const std::string line = absl::StrCat(testing::BinaryDir(), "/dynamemd --db ", dir,
                                        "/refused.db ", flags, " >", out, " 2>&1");
  const int status = std::system(line.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, testing::Slurp(out)};
}

TEST_F(AuthTest, RefusesToServeBeyondLoopbackWithoutTokensAndTls) {
  const std::string tls =
      absl::StrCat("--tls_cert ", tls_.server_cert, " --tls_key ", tls_.server_key);
  for (const std::string& flags : {std::string("--address 0.0.0.0:0"),
                                   absl::StrCat("--address 0.0.0.0:0 --auth_tokens ", tokens_),
                                   absl::StrCat("--address [::]:0 ", tls)}) {
    const auto [status, output] = RunRefused(dir_, flags);
    EXPECT_EQ(status, 2) << flags;
    EXPECT_THAT(output, HasSubstr("refusing to serve")) << flags;
    EXPECT_THAT(output, HasSubstr("--insecure")) << flags;
    EXPECT_EQ(std::count(output.begin(), output.end(), '\n'), 1) << output;
  }
}

TEST_F(AuthTest, ABrokenTokenOrTlsFileAtStartIsOneLineAndExitTwo) {
  Write(dir_ + "/short", "admin-token-0123456789\nshort read\n");
  Write(dir_ + "/pattern", "admin-token-0123456789 write lab-*,,x\n");
  Write(dir_ + "/empty", "# nothing\n\n");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"--auth_tokens " + dir_ + "/short", "short: line 2: the token has 5 characters"},
      {"--auth_tokens " + dir_ + "/pattern", "pattern: line 1: a session pattern is empty"},
      {"--auth_tokens " + dir_ + "/empty", "empty: no token"},
      {"--auth_tokens " + dir_ + "/missing", "cannot open the token file"},
      {"--tls_cert " + tls_.server_cert, "--tls_cert and --tls_key go together"},
      {absl::StrCat("--tls_cert ", tls_.server_cert, " --tls_key ", tls_.client_key),
       "is not the key of the certificate"},
      {absl::StrCat("--tls_cert ", tls_.server_key, " --tls_key ", tls_.server_key),
       "no PEM certificate"},
  };
  for (const auto& [flags, message] : cases) {
    const auto [status, output] = RunRefused(dir_, "--address 127.0.0.1:0 " + flags);
    EXPECT_EQ(status, 2) << flags;
    EXPECT_THAT(output, HasSubstr(message)) << flags;
    EXPECT_EQ(std::count(output.begin(), output.end(), '\n'), 1) << output;
    EXPECT_THAT(output, Not(HasSubstr("token-0123456789")));
  }
}

}  // namespace
}  // namespace dynamem
