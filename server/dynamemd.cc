// dynamemd: the dynamem daemon. Serves dynamem.v1.Dynamem, the standard gRPC health service and
// server reflection on --address, with every session stored in the SQLite file --db. SIGINT and
// SIGTERM drain the streams, checkpoint every agent, commit the store and exit 0. Flags may also
// come from a file: --flagfile=PATH, one --flag=value per line.
#include <signal.h>

#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "grpcpp/security/server_credentials.h"
#include "grpcpp/server.h"
#include "grpcpp/server_builder.h"
#include "proto/dynamem/v1/limits.h"
#include "server/service/dynamem_service.h"
#include "server/session/session_manager.h"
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

namespace {

int Fail(const absl::Status& status) {
  std::cerr << "dynamemd: " << status.message() << "\n";
  return 1;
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

  // The signals are taken by a thread of ours (sigwait), so every other thread blocks them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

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

  auto service = std::make_unique<dynamem::server::DynamemService>(manager->get());
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(absl::GetFlag(FLAGS_address), grpc::InsecureServerCredentials(), &port);
  // gRPC sets SO_REUSEPORT by default: a second daemon on the same port would then share the
  // connections, each with its own database. Refuse instead ("cannot listen").
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.RegisterService(service.get());
  builder.SetMaxReceiveMessageSize(dynamem::v1::kMaxMessageBytes);
  builder.SetMaxSendMessageSize(dynamem::v1::kMaxMessageBytes);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    return Fail(absl::UnavailableError(
        absl::StrCat("cannot listen on ", absl::GetFlag(FLAGS_address))));
  }
  // With port 0 the system chose one: print the address clients can use.
  const std::string address = absl::GetFlag(FLAGS_address);
  const std::string listening =
      absl::StrCat(address.substr(0, address.rfind(':')), ":", port);
  std::cout << "dynamemd: serving on " << listening << " (db "
            << store_options->path << ", " << (*manager)->List().size() << " sessions, ready in "
            << absl::FormatDuration(absl::Now() - start) << ")" << std::endl;

  int signal_number = 0;
  sigwait(&signals, &signal_number);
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
