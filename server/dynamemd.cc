// dynamemd: the dynamem daemon. Serves dynamem.v1.Dynamem and the standard gRPC health service
// (and server reflection with --reflection) on --address, with every session stored in the
// SQLite file --db. --auth_tokens checks every call's bearer token; --tls_cert and --tls_key
// serve TLS, --tls_client_ca requires client certificates (docs/security.md). An address beyond
// loopback is refused without both, unless --insecure. SIGHUP re-reads the token file and
// checks the certificate files. --restore_backup FILE installs a backup as --db and exits.
// SIGINT and SIGTERM drain the streams, checkpoint every agent, commit the store and exit 0.
// Flags may also come from a file: --flagfile=PATH, one --flag=value per line. A flag or file
// that is wrong is one line on stderr and exit status 2.
#include <arpa/inet.h>
#include <signal.h>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "grpcpp/impl/server_builder_option.h"
#include "grpcpp/impl/server_builder_plugin.h"
#include "grpcpp/security/server_credentials.h"
#include "grpcpp/server.h"
#include "grpcpp/server_builder.h"
#include "proto/dynamem/v1/limits.h"
#include "server/service/auth.h"
#include "server/service/dynamem_service.h"
#include "server/service/tls.h"
#include "server/session/session_manager.h"
#include "server/store/backup.h"
#include "server/store/store.h"

ABSL_FLAG(std::string, address, "127.0.0.1:50051", "HOST:PORT to listen on");
ABSL_FLAG(std::string, db, "./dynamem.db", "the SQLite database file (created if missing)");
ABSL_FLAG(std::string, durability, "normal",
          "normal: WAL with synchronous=NORMAL (a committed transaction survives a crash of the "
          "daemon; a power loss may lose the last ones); full: synchronous=FULL (it survives a "
          "power loss too, at a cost in Ingest throughput)");
ABSL_FLAG(int, commit_delay_ms, 10,
          "the longest a learned transition waits for its group commit, milliseconds");
ABSL_FLAG(int, checkpoint_interval_s, 30,
          "how often agents that learned are checkpointed, seconds (a crash loses at most this "
          "much of the agents' learning; every committed transition survives)");
ABSL_FLAG(int, max_sessions, 1000, "the most sessions the daemon holds");
ABSL_FLAG(int, drain_timeout_s, 5,
          "on SIGINT/SIGTERM, how long streams get to finish before they are cancelled");
ABSL_FLAG(std::string, auth_tokens, "",
          "the token file: one rule a line, TOKEN ROLE [SESSION_PATTERN,...] (roles read, write, "
          "admin; fnmatch patterns on session names, none: every session; a token alone: admin "
          "everywhere). Every call must then carry 'authorization: Bearer TOKEN'. Re-read on "
          "SIGHUP. Default: none, every call is allowed");
ABSL_FLAG(std::string, tls_cert, "",
          "PEM certificate chain of the daemon: serve TLS (with --tls_key)");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA certificates: every client must present a certificate they sign (mutual TLS)");
ABSL_FLAG(bool, insecure, false,
          "serve on an address beyond loopback without --auth_tokens and TLS");
ABSL_FLAG(bool, reflection, false, "serve gRPC server reflection (open to any client)");

// Backups.
ABSL_FLAG(std::string, restore_backup, "",
          "install this file (written by `dynamem backup`) as --db, then exit without serving: "
          "it must pass PRAGMA quick_check, and --db must not be open in a running daemon");

namespace {

int Fail(const absl::Status& status) {
  std::cerr << "dynamemd: " << status.message() << "\n";
  return 1;
}

// A flag or a file that is wrong: nothing was started.
int Refuse(const absl::Status& status) {
  std::cerr << "dynamemd: " << status.message() << "\n";
  return 2;
}

// Whether HOST:PORT (or a unix: socket) is reachable from this machine only.
bool IsLoopback(const std::string& address) {
  if (address.rfind("unix:", 0) == 0) return true;
  std::string host = address.substr(0, address.rfind(':'));
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  if (host == "localhost") return true;
  in_addr v4;
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6;
  return inet_pton(AF_INET6, host.c_str(), &v6) == 1 && IN6_IS_ADDR_LOOPBACK(&v6);
}

// The TLS files of the flags, checked and put in use (their copies beside --db); null without
// --tls_cert and --tls_key.
absl::StatusOr<std::unique_ptr<dynamem::server::TlsFiles>> TlsFromFlags() {
  dynamem::server::TlsOptions options;
  options.cert = absl::GetFlag(FLAGS_tls_cert);
  options.key = absl::GetFlag(FLAGS_tls_key);
  options.client_ca = absl::GetFlag(FLAGS_tls_client_ca);
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!options.enabled()) return nullptr;
  return dynamem::server::TlsFiles::Install(options, absl::GetFlag(FLAGS_db));
}

// Leaves server reflection out: linking gRPC's reflection library registers its plugin with
// every ServerBuilder at static initialization, so it is on unless taken off again.
class WithoutReflection final : public grpc::ServerBuilderOption {
 public:
  void UpdateArguments(grpc::ChannelArguments*) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>* plugins) override {
    plugins->erase(std::remove_if(plugins->begin(), plugins->end(),
                                  [](const std::unique_ptr<grpc::ServerBuilderPlugin>& plugin) {
                                    return plugin->name() == "proto_server_reflection";
                                  }),
                   plugins->end());
  }
};

// SIGHUP: the token file again (a broken one keeps the rules in force) and a check of the
// certificate files, which gRPC re-reads on its own. One line each.
void Reload(dynamem::server::Authorizer* authorizer, dynamem::server::TlsFiles* tls) {
  if (authorizer != nullptr) {
    absl::StatusOr<size_t> tokens = authorizer->Reload();
    if (tokens.ok()) {
      std::cerr << "dynamemd: SIGHUP: " << *tokens << " tokens from " << authorizer->path()
                << std::endl;
    } else {
      std::cerr << "dynamemd: SIGHUP: the previous tokens stay: " << tokens.status().message()
                << std::endl;
    }
  }
  if (tls != nullptr) {
    if (absl::Status s = tls->Reload(); s.ok()) {
      std::cerr << "dynamemd: SIGHUP: the TLS files are in use (new connections within "
                << absl::FormatDuration(tls->options().refresh) << ")" << std::endl;
    } else {
      std::cerr << "dynamemd: SIGHUP: the TLS files in use stay: " << s.message() << std::endl;
    }
  }
}

absl::StatusOr<dynamem::server::StoreOptions> StoreOptionsFromFlags() {
  dynamem::server::StoreOptions options;
  options.path = absl::GetFlag(FLAGS_db);
  const std::string durability = absl::GetFlag(FLAGS_durability);
  if (durability == "normal") {
    options.durability = dynamem::server::Durability::kNormal;
  } else if (durability == "full") {
    options.durability = dynamem::server::Durability::kFull;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("--durability must be normal or full, got '", durability, "'"));
  }
  const int delay = absl::GetFlag(FLAGS_commit_delay_ms);
  if (delay < 0 || delay > 10000) {
    return absl::InvalidArgumentError(
        absl::StrCat("--commit_delay_ms must be in [0, 10000], got ", delay));
  }
  options.commit_delay = absl::Milliseconds(delay);
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return options;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "dynamemd [--address HOST:PORT] [--db PATH] [--durability normal|full] ...: the dynamem "
      "daemon (see --helpfull for every flag)");
  absl::ParseCommandLine(argc, argv);

  if (const std::string backup = absl::GetFlag(FLAGS_restore_backup); !backup.empty()) {
    const std::string db = absl::GetFlag(FLAGS_db);
    if (absl::Status s = dynamem::server::InstallBackup(backup, db); !s.ok()) return Fail(s);
    std::cout << "dynamemd: " << backup << " restored as " << db << std::endl;
    return 0;
  }

  // The signals are taken by a thread of ours (sigwait), so every other thread blocks them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  const std::string address = absl::GetFlag(FLAGS_address);
  absl::StatusOr<std::unique_ptr<dynamem::server::TlsFiles>> tls = TlsFromFlags();
  if (!tls.ok()) return Refuse(tls.status());
  std::unique_ptr<dynamem::server::Authorizer> authorizer;
  if (const std::string path = absl::GetFlag(FLAGS_auth_tokens); !path.empty()) {
    absl::StatusOr<std::unique_ptr<dynamem::server::Authorizer>> loaded =
        dynamem::server::Authorizer::Load(path);
    if (!loaded.ok()) return Refuse(loaded.status());
    authorizer = *std::move(loaded);
  }
  if (!IsLoopback(address) && (authorizer == nullptr || *tls == nullptr) &&
      !absl::GetFlag(FLAGS_insecure)) {
    return Refuse(absl::FailedPreconditionError(absl::StrCat(
        "refusing to serve ", address,
        " beyond loopback without --auth_tokens and --tls_cert/--tls_key (--insecure to do it "
        "anyway)")));
  }

  absl::StatusOr<dynamem::server::StoreOptions> store_options = StoreOptionsFromFlags();
  if (!store_options.ok()) return Fail(store_options.status());
  dynamem::server::SessionManagerOptions manager_options;
  const int interval = absl::GetFlag(FLAGS_checkpoint_interval_s);
  if (interval < 1) return Fail(absl::InvalidArgumentError("--checkpoint_interval_s must be >= 1"));
  manager_options.checkpoint_interval = absl::Seconds(interval);
  manager_options.max_sessions = absl::GetFlag(FLAGS_max_sessions);
  if (manager_options.max_sessions < 1) {
    return Fail(absl::InvalidArgumentError("--max_sessions must be >= 1"));
  }

  const absl::Time start = absl::Now();
  absl::StatusOr<std::unique_ptr<dynamem::server::Store>> store =
      dynamem::server::Store::Open(*store_options);
  if (!store.ok()) return Fail(store.status());
  absl::StatusOr<std::unique_ptr<dynamem::server::SessionManager>> manager =
      dynamem::server::SessionManager::Open(store->get(), manager_options);
  if (!manager.ok()) return Fail(manager.status());

  auto service = std::make_unique<dynamem::server::DynamemService>(
      manager->get(), std::thread::hardware_concurrency(), authorizer.get());
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  if (absl::GetFlag(FLAGS_reflection)) {
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  } else {
    builder.SetOption(std::make_unique<WithoutReflection>());
  }
  int port = 0;
  builder.AddListeningPort(address, dynamem::server::ServerCredentials(tls->get()), &port);
  // gRPC sets SO_REUSEPORT by default: a second daemon on the same port would then share the
  // connections, each with its own database. Refuse instead ("cannot listen").
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.RegisterService(service.get());
  builder.SetMaxReceiveMessageSize(dynamem::v1::kMaxMessageBytes);
  builder.SetMaxSendMessageSize(dynamem::v1::kMaxMessageBytes);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    return Fail(absl::UnavailableError(absl::StrCat("cannot listen on ", address)));
  }
  // With port 0 the system chose one: print the address clients can use.
  const std::string listening = absl::StrCat(address.substr(0, address.rfind(':')), ":", port);
  std::cout << "dynamemd: serving on " << listening << " (db " << store_options->path << ", "
            << (*manager)->List().size() << " sessions, "
            << (*tls == nullptr                       ? "plaintext"
                : (*tls)->options().client_ca.empty() ? "TLS"
                                                      : "mutual TLS")
            << ", " << (authorizer ? absl::StrCat(authorizer->tokens(), " tokens") : "no tokens")
            << ", ready in " << absl::FormatDuration(absl::Now() - start) << ")" << std::endl;

  int signal_number = 0;
  while (sigwait(&signals, &signal_number) == 0 && signal_number == SIGHUP) {
    Reload(authorizer.get(), tls->get());
  }
  server->GetHealthCheckService()->SetServingStatus(false);
  service->BeginShutdown();
  std::cout << "dynamemd: " << (signal_number == SIGINT ? "SIGINT" : "SIGTERM")
            << ": draining streams" << std::endl;
  // The streams get the drain timeout to end; then the server stops at once, cancelling what is
  // left: a deadline given to Shutdown instead would be waited out whenever a client is still
  // connected, even one with no call open.
  const absl::Duration drain = absl::Seconds(absl::GetFlag(FLAGS_drain_timeout_s));
  if (!service->AwaitNoCalls(drain)) {
    std::cout << "dynamemd: calls still open after " << absl::FormatDuration(drain)
              << " are cancelled" << std::endl;
  }
  server->Shutdown(std::chrono::system_clock::now());
  server->Wait();
  server.reset();
  service.reset();  // the learning of the last answered steps runs here
  absl::Status checkpointed = (*manager)->CheckpointAll();
  absl::Status flushed = (*store)->Flush();
  manager->reset();
  store->reset();
  if (!checkpointed.ok()) return Fail(checkpointed);
  if (!flushed.ok()) return Fail(flushed);
  std::cout << "dynamemd: checkpointed and committed; bye" << std::endl;
  return 0;
}
