// dynamemd: the dynamem daemon. Serves dynamem.v1.Dynamem and the standard gRPC health service
// (and server reflection with --reflection) on --address, with every session stored in the
// SQLite file --db. --auth_tokens checks every call's bearer token; --tls_cert and --tls_key
// serve TLS, --tls_client_ca requires client certificates (docs/security.md). An address beyond
// loopback is refused without both, unless --insecure. SIGHUP re-reads the token file and
// checks the certificate files. The health service answers at once: "" (liveness) SERVING, and
// dynamem.v1.Dynamem (readiness) SERVING once every session is loaded (docs/operations.md).
// --log_format, --log_level and --metrics_address are the event log and the Prometheus endpoint.
// What clients may take (messages, streams, connections, sessions, memory, planning time,
// client ids) is bounded by flags with safe defaults, each refusal naming its flag
// (docs/security.md). --restore_backup FILE installs a backup as --db and exits. SIGINT and SIGTERM
// drain the streams, checkpoint every agent, commit the store and exit 0. Flags may also come from
// a file: --flagfile=PATH, one --flag=value per line. A flag or file that is wrong is one line on
// stderr and exit status 2.
#include <arpa/inet.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <climits>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/generic/async_generic_service.h"
#include "grpcpp/health_check_service_interface.h"
#include "grpcpp/impl/server_builder_option.h"
#include "grpcpp/impl/server_builder_plugin.h"
#include "grpcpp/resource_quota.h"
#include "grpcpp/security/server_credentials.h"
#include "grpcpp/server.h"
#include "grpcpp/server_builder.h"
#include "grpcpp/support/server_interceptor.h"
#include "proto/convert/replica.h"
#include "proto/convert/stored_options.h"
#include "proto/dynamem/v1/limits.h"
#include "server/ops/log.h"
#include "server/ops/metrics.h"
#include "server/ops/metrics_server.h"
#include "server/service/auth.h"
#include "server/service/daemon_metrics.h"
#include "server/service/dynamem_service.h"
#include "server/service/replica_record.h"
#include "server/service/rpc_metrics.h"
#include "server/service/session_stream.h"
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

// Operations: the event log and the metrics endpoint (docs/operations.md).
ABSL_FLAG(std::string, log_format, "text",
          "text: one line per event on stderr, 'TIME LEVEL EVENT key=value ...'; json: one JSON "
          "object per line");
ABSL_FLAG(std::string, log_level, "info",
          "the least severe events logged: debug, info, warning (refused requests, failed "
          "reloads), error or off");
ABSL_FLAG(std::string, metrics_address, "",
          "HOST:PORT to serve Prometheus metrics on, at /metrics over plain HTTP (port 0 picks "
          "one and logs it). Default: none");
// Integrity: the offline check and the background one (docs/reliability.md).
ABSL_FLAG(bool, check, false,
          "check --db and exit instead of serving: PRAGMA quick_check, every row's checksum, "
          "every log against its recorded and acknowledged size; prints each finding with its "
          "table, session and row; exit 0 when clean, 1 with findings");
ABSL_FLAG(int, check_interval_s, 3600,
          "while serving, check the whole database as --check does every this many seconds and "
          "print what is found; 0: never");
// Limits (docs/security.md): what one client, or all of them, can take of the daemon.
// Export and import travel in chunks of about 1 MiB (an agent state part, a batch of
// transitions, a header whose agent state is at most a part), so 4 MiB leaves them room.
ABSL_FLAG(int, max_receive_message_bytes, 4 << 20,
          "the largest message the daemon accepts, bytes; a larger one ends its call "
          "RESOURCE_EXHAUSTED");
static_assert(dynamem::server::kAgentStatePart <= (1 << 20) &&
                  dynamem::server::SessionManager::kChunkBytes <= (1 << 20),
              "an import's chunks must fit the default receive limit with room");
ABSL_FLAG(int, max_streams, 2048,
          "Control and Ingest streams open at once, over every connection; the next one is "
          "refused RESOURCE_EXHAUSTED (QUOTA_EXCEEDED)");
ABSL_FLAG(int, max_streams_per_connection, 256,
          "HTTP/2 streams open at once on one connection (calls beyond it wait for one to end)");
ABSL_FLAG(int, keepalive_time_s, 30,
          "the daemon pings a connection with calls open after this long without a frame, "
          "seconds: a robot gone without a FIN is found out");
ABSL_FLAG(int, keepalive_timeout_s, 10,
          "a ping unanswered this long closes the connection and cancels its calls, seconds");
ABSL_FLAG(int, min_ping_interval_s, 10,
          "a client that pings more often than this (seconds) is sent GOAWAY; pings without a "
          "call open are refused likewise");
ABSL_FLAG(int, max_connection_idle_s, 900,
          "a connection with no call open for this long is closed, seconds (0: never)");
ABSL_FLAG(int, max_connection_age_s, 0,
          "a connection is asked to go away after this long, seconds (0: never); its calls then "
          "get --max_connection_age_grace_s to end, and the client library reconnects");
ABSL_FLAG(int, max_connection_age_grace_s, 3600,
          "how long a connection's calls may go on after its --max_connection_age, seconds (a "
          "Control stream lasts as long as its robot runs)");
ABSL_FLAG(int64_t, grpc_memory_bytes, int64_t{1} << 30,
          "gRPC's resource quota: the memory its buffers may take, bytes; past it gRPC refuses "
          "new streams and reads");
ABSL_FLAG(int, grpc_max_threads, 256, "gRPC's resource quota: its threads at most");
ABSL_FLAG(int64_t, memory_budget_bytes, 0,
          "the most bytes every session's samples, trees and weights may take together, as "
          "estimated (GetStats shows it); past it creates, and Ingest and Control that would "
          "grow a memory not yet full, are refused RESOURCE_EXHAUSTED. 0: half of this "
          "machine's physical memory");
ABSL_FLAG(int, client_ttl_s, 7 * 86400,
          "a client id not seen for this long, seconds (with no stream open and everything it "
          "sent durable), is forgotten with its watermark: it then numbers from scratch");
ABSL_FLAG(int64_t, max_planning_time_us, 1000000,
          "the most a session's options.agent.planning.time_us may be, microseconds (a plan "
          "lets the session's reads in, and another client's step or batch ends it)");
// Capacity (docs/api.md): a new session's memory is bounded unless it says otherwise.
ABSL_FLAG(uint64_t, default_capacity, dynamem::CapacityLimits().default_capacity,
          "the capacity (stored transitions, the oldest replaced first) of a new session whose "
          "options.model.capacity is 0; in [4096, --max_capacity]");
ABSL_FLAG(uint64_t, max_capacity, dynamem::CapacityLimits().max_capacity,
          "the most options.model.capacity a create or an import may give, at most 2^31; 0: no "
          "maximum, and options.model.unbounded_capacity is allowed");
// Sharding (docs/scaling.md).
ABSL_FLAG(uint32_t, replicas, 1,
          "the replicas of the fleet this daemon belongs to, in [1, 1024]: it creates, imports, "
          "restores and serves only the sessions whose name's CRC-32 modulo --replicas is "
          "--replica_index (FAILED_PRECONDITION, WRONG_REPLICA, for the others)");
ABSL_FLAG(uint32_t, replica_index, 0, "this daemon's place in the fleet, in [0, --replicas)");
// Backups.
ABSL_FLAG(std::string, restore_backup, "",
          "install this file (written by `dynamem backup`) as --db, then exit without serving: "
          "it must pass PRAGMA quick_check, and --db must not be open in a running daemon");

namespace {

// The health service's name for readiness: SERVING once every session is loaded and the API
// is served ("" is liveness: SERVING from the start).
constexpr char kReadiness[] = "dynamem.v1.Dynamem";

int Fail(const absl::Status& status) {
  std::cerr << "dynamemd: " << status.message() << "\n";
  return 1;
}

// A flag or a file that is wrong: nothing was started.
int Refuse(const absl::Status& status) {
  std::cerr << "dynamemd: " << status.message() << "\n";
  return 2;
}

// HOST:PORT with a port gRPC can bind (0: one the system picks), or unix:PATH. gRPC itself
// takes a port above 65535 modulo 65536.
absl::Status CheckAddress(const std::string& address) {
  if (absl::StartsWith(address, "unix:")) return absl::OkStatus();
  const size_t colon = address.rfind(':');
  int port = -1;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(absl::string_view(address).substr(colon + 1), &port) || port < 0 ||
      port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--address must be HOST:PORT with PORT in [0, 65535], or unix:PATH; got '", address, "'"));
  }
  return absl::OkStatus();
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
// certificate files, which gRPC re-reads on its own. One event each.
void Reload(dynamem::server::Authorizer* authorizer, dynamem::server::TlsFiles* tls) {
  using dynamem::ops::Log;
  using dynamem::ops::LogLevel;
  if (authorizer != nullptr) {
    absl::StatusOr<size_t> tokens = authorizer->Reload();
    if (tokens.ok()) {
      Log(LogLevel::kInfo, "tokens_reloaded",
          {{"tokens", absl::StrCat(*tokens)}, {"file", authorizer->path()}});
    } else {
      Log(LogLevel::kWarning, "tokens_reload_failed",
          {{"file", authorizer->path()},
           {"cause", std::string(tokens.status().message())},
           {"kept", "the previous tokens"}});
    }
  }
  if (tls != nullptr) {
    if (absl::Status s = tls->Reload(); s.ok()) {
      Log(LogLevel::kInfo, "tls_reloaded",
          {{"new_connections_within", absl::FormatDuration(tls->options().refresh)}});
    } else {
      Log(LogLevel::kWarning, "tls_reload_failed",
          {{"cause", std::string(s.message())}, {"kept", "the TLS files in use"}});
    }
  }
}

// The event log's options from --log_format and --log_level.
absl::StatusOr<dynamem::ops::LogOptions> LogOptionsFromFlags() {
  dynamem::ops::LogOptions options;
  absl::StatusOr<dynamem::ops::LogFormat> format =
      dynamem::ops::ParseLogFormat(absl::GetFlag(FLAGS_log_format), "--log_format");
  if (!format.ok()) return format.status();
  absl::StatusOr<dynamem::ops::LogLevel> level =
      dynamem::ops::ParseLogLevel(absl::GetFlag(FLAGS_log_level), "--log_level");
  if (!level.ok()) return level.status();
  options.format = *format;
  options.level = *level;
  return options;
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

// --check: the findings of the database at `options.path`, printed; 0 when there are none.
int CheckDatabase(const dynamem::server::StoreOptions& options) {
  absl::StatusOr<std::unique_ptr<dynamem::server::Store>> store =
      dynamem::server::Store::Open(options);
  if (!store.ok()) return Fail(store.status());
  absl::StatusOr<std::vector<dynamem::server::Finding>> findings = (*store)->Check();
  if (!findings.ok()) return Fail(findings.status());
  // The marks file's damage is an open finding only (Check reads the marks as loaded).
  size_t count = findings->size();
  for (const std::string& line : (*store)->open_findings()) {
    if (line.rfind("quick_check: ", 0) == 0) continue;  // Check ran it again
    std::cout << "dynamemd --check: " << line << "\n";
    ++count;
  }
  for (const dynamem::server::Finding& f : *findings) {
    std::cout << "dynamemd --check: " << dynamem::server::ToString(f) << "\n";
  }
  std::cout << "dynamemd --check: " << options.path << ": " << count
            << (count == 1 ? " finding" : " findings") << std::endl;
  return count == 0 ? 0 : 1;
}

// The background check every `interval_s` seconds until `stop`: SessionManager::CheckStore
// (which quarantines the sessions a finding names), each finding logged. No thread for 0.
std::thread StartBackgroundCheck(dynamem::server::SessionManager* manager, int interval_s,
                                 absl::Notification* stop) {
  if (interval_s == 0) return std::thread();
  const absl::Duration interval = absl::Seconds(interval_s);
  return std::thread([=] {
    while (!stop->WaitForNotificationWithTimeout(interval)) {
      absl::StatusOr<std::vector<dynamem::server::Finding>> findings = manager->CheckStore();
      if (!findings.ok()) {
        dynamem::ops::Log(dynamem::ops::LogLevel::kError, "check_failed",
                          {{"cause", dynamem::ops::StatusField(findings.status())}});
        continue;
      }
      for (const dynamem::server::Finding& f : *findings) {
        dynamem::ops::Log(dynamem::ops::LogLevel::kError, "check_finding",
                          {{"finding", dynamem::server::ToString(f)}});
      }
      dynamem::ops::Log(
          findings->empty() ? dynamem::ops::LogLevel::kInfo : dynamem::ops::LogLevel::kError,
          "checked", {{"findings", absl::StrCat(findings->size())}});
    }
  });
}

// The gRPC server's limits of the flags above, each checked: one line naming the flag when out
// of range.
absl::Status ApplyGrpcLimits(grpc::ServerBuilder& builder) {
  struct Bounded {
    const char* flag;
    int64_t value, min, max;
  };
  const Bounded flags[] = {
      {"max_receive_message_bytes", absl::GetFlag(FLAGS_max_receive_message_bytes), 1 << 16,
       dynamem::v1::kMaxMessageBytes},
      {"max_streams", absl::GetFlag(FLAGS_max_streams), 1, 1 << 20},
      {"max_streams_per_connection", absl::GetFlag(FLAGS_max_streams_per_connection), 1, 1 << 20},
      {"keepalive_time_s", absl::GetFlag(FLAGS_keepalive_time_s), 1, 86400},
      {"keepalive_timeout_s", absl::GetFlag(FLAGS_keepalive_timeout_s), 1, 3600},
      {"min_ping_interval_s", absl::GetFlag(FLAGS_min_ping_interval_s), 1, 86400},
      {"max_connection_idle_s", absl::GetFlag(FLAGS_max_connection_idle_s), 0, 1 << 30},
      {"max_connection_age_s", absl::GetFlag(FLAGS_max_connection_age_s), 0, 1 << 30},
      {"max_connection_age_grace_s", absl::GetFlag(FLAGS_max_connection_age_grace_s), 0, 1 << 30},
      {"grpc_memory_bytes", absl::GetFlag(FLAGS_grpc_memory_bytes), 1 << 20, int64_t{1} << 40},
      {"grpc_max_threads", absl::GetFlag(FLAGS_grpc_max_threads), 4, 1 << 16},
      {"drain_timeout_s", absl::GetFlag(FLAGS_drain_timeout_s), 0, 3600},
  };
  for (const Bounded& f : flags) {
    if (f.value < f.min || f.value > f.max) {
      return absl::InvalidArgumentError(
          absl::StrCat("--", f.flag, " must be in [", f.min, ", ", f.max, "], got ", f.value));
    }
  }
  // Milliseconds of a flag in seconds, as gRPC's int arguments take them (INT_MAX: never).
  const auto ms = [](int seconds) {
    return seconds == 0 ? INT_MAX : static_cast<int>(std::min<int64_t>(INT_MAX, seconds * 1000LL));
  };
  builder.SetMaxReceiveMessageSize(absl::GetFlag(FLAGS_max_receive_message_bytes));
  builder.SetMaxSendMessageSize(dynamem::v1::kMaxMessageBytes);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS,
                             absl::GetFlag(FLAGS_max_streams_per_connection));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, ms(absl::GetFlag(FLAGS_keepalive_time_s)));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
                             ms(absl::GetFlag(FLAGS_keepalive_timeout_s)));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 0);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                             ms(absl::GetFlag(FLAGS_min_ping_interval_s)));
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 2);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS,
                             ms(absl::GetFlag(FLAGS_max_connection_idle_s)));
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS,
                             ms(absl::GetFlag(FLAGS_max_connection_age_s)));
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS,
                             ms(absl::GetFlag(FLAGS_max_connection_age_grace_s)));
  grpc::ResourceQuota quota("dynamemd");
  quota.Resize(static_cast<size_t>(absl::GetFlag(FLAGS_grpc_memory_bytes)));
  quota.SetMaxThreads(absl::GetFlag(FLAGS_grpc_max_threads));
  builder.SetResourceQuota(quota);
  return absl::OkStatus();
}

// --default_capacity and --max_capacity; INVALID_ARGUMENT naming the flag.
absl::StatusOr<dynamem::CapacityLimits> CapacityFromFlags() {
  dynamem::CapacityLimits limits;
  limits.default_capacity = absl::GetFlag(FLAGS_default_capacity);
  limits.max_capacity = absl::GetFlag(FLAGS_max_capacity);
  if (absl::Status s = limits.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("--", s.message()));
  }
  return limits;
}

// The session manager's options from their flags; INVALID_ARGUMENT naming the flag.
absl::StatusOr<dynamem::server::SessionManagerOptions> ManagerOptionsFromFlags() {
  dynamem::server::SessionManagerOptions options;
  const int interval = absl::GetFlag(FLAGS_checkpoint_interval_s);
  if (interval < 1) return absl::InvalidArgumentError("--checkpoint_interval_s must be >= 1");
  options.checkpoint_interval = absl::Seconds(interval);
  options.max_sessions = absl::GetFlag(FLAGS_max_sessions);
  if (options.max_sessions < 1) return absl::InvalidArgumentError("--max_sessions must be >= 1");
  const int64_t max_planning_us = absl::GetFlag(FLAGS_max_planning_time_us);
  if (max_planning_us < 1 || max_planning_us > 1000000000) {
    return absl::InvalidArgumentError(
        absl::StrCat("--max_planning_time_us must be in [1, 1e9], got ", max_planning_us));
  }
  options.max_planning_time = absl::Microseconds(max_planning_us);
  const int client_ttl = absl::GetFlag(FLAGS_client_ttl_s);
  if (client_ttl < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("--client_ttl_s must be >= 1, got ", client_ttl));
  }
  options.client_ttl = absl::Seconds(client_ttl);
  if (absl::StatusOr<dynamem::CapacityLimits> capacity = CapacityFromFlags(); capacity.ok()) {
    options.capacity = *capacity;
  } else {
    return capacity.status();
  }
  const int64_t budget = absl::GetFlag(FLAGS_memory_budget_bytes);
  if (budget < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("--memory_budget_bytes must be >= 0, got ", budget));
  }
  options.memory_budget_bytes =
      budget > 0 ? static_cast<uint64_t>(budget)
                 : static_cast<uint64_t>(sysconf(_SC_PHYS_PAGES)) * sysconf(_SC_PAGE_SIZE) / 2;
  return options;
}

// What the loading phase opened: the store and its sessions.
struct Loaded {
  std::unique_ptr<dynamem::server::Store> store;
  std::unique_ptr<dynamem::server::SessionManager> manager;
};

// Opens the store and loads every session, for the server listening on `address`.
absl::StatusOr<Loaded> LoadSessions(const std::string& address,
                                    const dynamem::server::StoreOptions& store_options,
                                    const dynamem::server::SessionManagerOptions& manager_options) {
  dynamem::ops::Log(dynamem::ops::LogLevel::kInfo, "loading",
                    {{"address", address}, {"db", store_options.path}});
  absl::StatusOr<std::unique_ptr<dynamem::server::Store>> store =
      dynamem::server::Store::Open(store_options);
  if (!store.ok()) return store.status();
  absl::StatusOr<std::unique_ptr<dynamem::server::SessionManager>> manager =
      dynamem::server::SessionManager::Open(store->get(), manager_options);
  if (!manager.ok()) return manager.status();
  return Loaded{*std::move(store), *std::move(manager)};
}

// --restore_backup: installs `backup` as --db; 0 once it is.
int RestoreBackup(const std::string& backup) {
  const std::string db = absl::GetFlag(FLAGS_db);
  if (absl::Status s = dynamem::server::InstallBackup(backup, db); !s.ok()) return Fail(s);
  std::cout << "dynamemd: " << backup << " restored as " << db << std::endl;
  return 0;
}

// The signals that stop the daemon or reload it, blocked in every thread started from here on:
// the main thread takes them with sigwait.
sigset_t BlockDaemonSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

// Who may call, from the flags: the address, its TLS files and its tokens (null: none).
struct Access {
  std::string address;
  std::unique_ptr<dynamem::server::TlsFiles> tls;
  std::unique_ptr<dynamem::server::Authorizer> authorizer;
};

// --address, the TLS flags and --auth_tokens, checked; FAILED_PRECONDITION for an address
// beyond loopback served without both tokens and TLS (unless --insecure).
absl::StatusOr<Access> AccessFromFlags() {
  Access access;
  access.address = absl::GetFlag(FLAGS_address);
  if (absl::Status s = CheckAddress(access.address); !s.ok()) return s;
  absl::StatusOr<std::unique_ptr<dynamem::server::TlsFiles>> tls = TlsFromFlags();
  if (!tls.ok()) return tls.status();
  access.tls = *std::move(tls);
  if (const std::string path = absl::GetFlag(FLAGS_auth_tokens); !path.empty()) {
    absl::StatusOr<std::unique_ptr<dynamem::server::Authorizer>> loaded =
        dynamem::server::Authorizer::Load(path);
    if (!loaded.ok()) return loaded.status();
    access.authorizer = *std::move(loaded);
  }
  if (!IsLoopback(access.address) && (access.authorizer == nullptr || access.tls == nullptr) &&
      !absl::GetFlag(FLAGS_insecure)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "refusing to serve ", access.address,
        " beyond loopback without --auth_tokens and --tls_cert/--tls_key (--insecure to do it "
        "anyway)"));
  }
  return access;
}

// --replicas and --replica_index, checked.
absl::StatusOr<dynamem::ReplicaPlace> ReplicaFromFlags() {
  const dynamem::ReplicaPlace place{absl::GetFlag(FLAGS_replicas),
                                    absl::GetFlag(FLAGS_replica_index)};
  if (absl::Status s = dynamem::CheckReplicaPlace(place, "--replicas", "--replica_index");
      !s.ok()) {
    return s;
  }
  return place;
}

// Serves until SIGINT or SIGTERM, reloading the tokens and certificates on each SIGHUP; the
// signal that stopped it.
int AwaitStop(const sigset_t& signals, const Access& access) {
  int signal_number = 0;
  while (sigwait(&signals, &signal_number) == 0 && signal_number == SIGHUP) {
    Reload(access.authorizer.get(), access.tls.get());
  }
  return signal_number;
}

// The metrics endpoint of --metrics_address, started (null without the flag).
absl::StatusOr<std::unique_ptr<dynamem::ops::MetricsServer>> StartMetrics(
    dynamem::ops::MetricsRegistry* metrics) {
  const std::string at = absl::GetFlag(FLAGS_metrics_address);
  if (at.empty()) return nullptr;
  absl::StatusOr<std::unique_ptr<dynamem::ops::MetricsServer>> started =
      dynamem::ops::MetricsServer::Start(at, "--metrics_address", metrics);
  if (!started.ok()) return started.status();
  dynamem::ops::Log(dynamem::ops::LogLevel::kInfo, "metrics_serving",
                    {{"address", (*started)->address()}, {"path", "/metrics"}});
  return started;
}

// What the open found wrong with the database and the sessions it quarantined, on stderr.
void ReportDamage(const Loaded& loaded, const std::string& path) {
  for (const std::string& line : loaded.store->open_findings()) {
    std::cerr << "dynamemd: " << path << ": " << line << "\n";
  }
  for (const dynamem::server::QuarantinedSession& q : loaded.manager->Quarantined()) {
    std::cerr << "dynamemd: session '" << q.name << "' is quarantined: " << q.finding.message()
              << std::endl;
  }
}

// The API's service, with the features and the replica place it reports; it serves once it is
// handed the loaded sessions.
std::unique_ptr<dynamem::server::DynamemService> MakeService(
    const Access& access, bool metrics, absl::Time start, const dynamem::ReplicaPlace& replica,
    const dynamem::ReplicaPlace& replica_flags, const std::string& db) {
  dynamem::server::ServiceLimits service_limits;
  service_limits.max_streams = absl::GetFlag(FLAGS_max_streams);
  auto service = std::make_unique<dynamem::server::DynamemService>(
      nullptr, std::thread::hardware_concurrency(), access.authorizer.get(), service_limits);
  std::vector<std::string> features;
  if (access.authorizer != nullptr) features.push_back("auth");
  if (metrics) features.push_back("metrics");
  if (access.tls != nullptr && !access.tls->options().client_ca.empty()) {
    features.push_back("mutual_tls");
  }
  if (absl::GetFlag(FLAGS_reflection)) features.push_back("reflection");
  if (access.tls != nullptr) features.push_back("tls");
  service->SetServerInfo(std::move(features), start);
  service->set_replica(replica);
  service->RecordReplicaAt(db, replica_flags);
  return service;
}

// The API's server and the address it listens on (with the port the system chose for port 0).
struct Listening {
  std::unique_ptr<grpc::Server> server;
  std::string address;
};

// The API's server on `address`, serving `service` with every call counted by `rpc_metrics`,
// alive (the health service's "" SERVING) and not ready (kReadiness NOT_SERVING) until the
// sessions are loaded; UNAVAILABLE when it cannot listen. One server from the start: a server
// stopped to hand the address over would cancel the calls it had taken and not yet answered.
absl::StatusOr<Listening> StartServer(grpc::ServerBuilder& builder, const std::string& address,
                                      const Access& access,
                                      dynamem::server::DynamemService* service,
                                      dynamem::server::RpcMetrics* rpc_metrics) {
  if (absl::GetFlag(FLAGS_reflection)) {
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  } else {
    builder.SetOption(std::make_unique<WithoutReflection>());
  }
  int port = 0;
  builder.AddListeningPort(address, dynamem::server::ServerCredentials(access.tls.get()), &port);
  // gRPC sets SO_REUSEPORT by default: a second daemon on the same port would then share the
  // connections, each with its own database. Refuse instead ("cannot listen").
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.RegisterService(service);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(rpc_metrics->InterceptorFactory());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", address));
  }
  server->GetHealthCheckService()->SetServingStatus(kReadiness, false);
  return Listening{std::move(server),
                   address.rfind("unix:", 0) == 0
                       ? address
                       : absl::StrCat(address.substr(0, address.rfind(':')), ":", port)};
}

// The line on stdout and the event that say the daemon serves, and its replica place when it
// is one of several or SetReplica's record overrides the flags.
void AnnounceServing(const Loaded& loaded, const std::string& listening, const Access& access,
                     const std::string& db, absl::Time start, const dynamem::ReplicaPlace& replica,
                     const dynamem::ReplicaPlace& replica_flags) {
  const dynamem::server::SessionManager& manager = *loaded.manager;
  std::cout << "dynamemd: serving on " << listening << " (db " << db << ", "
            << manager.List().size() << " sessions, "
            << (access.tls == nullptr                     ? "plaintext"
                : access.tls->options().client_ca.empty() ? "TLS"
                                                          : "mutual TLS")
            << ", "
            << (access.authorizer ? absl::StrCat(access.authorizer->tokens(), " tokens")
                                  : "no tokens")
            << ", " << manager.Quarantined().size() << " quarantined"
            << ", ready in " << absl::FormatDuration(absl::Now() - start) << ")" << std::endl;
  dynamem::ops::Log(dynamem::ops::LogLevel::kInfo, "started",
                    {{"address", listening},
                     {"db", db},
                     {"sessions", absl::StrCat(manager.List().size())},
                     {"ready_in", absl::FormatDuration(absl::Now() - start)}});
  if (replica.count > 1 || replica.index != replica_flags.index) {
    std::cout << "dynamemd: replica " << replica.index << " of " << replica.count
              << (replica.leaving() ? ", leaving" : "")
              << (replica.count != replica_flags.count || replica.index != replica_flags.index
                      ? " (the place SetReplica recorded, over the flags)"
                      : "")
              << std::endl;
  }
}

// SIGINT or SIGTERM (`signal_number`): readiness NOT_SERVING, every plan stopped, the streams
// given --drain_timeout_s to end, then the server stopped, cancelling what is left.
void Drain(grpc::Server* server, dynamem::server::DynamemService* service,
           dynamem::server::SessionManager* manager, int signal_number) {
  server->GetHealthCheckService()->SetServingStatus(false);
  service->BeginShutdown();
  // A plan in progress ends at its next model transition: the drain waits for no plan.
  for (const auto& session : manager->List()) session->StopPlanning();
  dynamem::ops::Log(dynamem::ops::LogLevel::kInfo, "stopping",
                    {{"signal", signal_number == SIGINT ? "SIGINT" : "SIGTERM"},
                     {"drain_timeout",
                      absl::FormatDuration(absl::Seconds(absl::GetFlag(FLAGS_drain_timeout_s)))}});
  // The streams get the drain timeout to end; then the server stops at once, cancelling what is
  // left: a deadline given to Shutdown instead would be waited out whenever a client is still
  // connected, even one with no call open.
  const absl::Duration drain = absl::Seconds(absl::GetFlag(FLAGS_drain_timeout_s));
  if (!service->AwaitNoCalls(drain)) {
    dynamem::ops::Log(dynamem::ops::LogLevel::kWarning, "drain_timed_out",
                      {{"after", absl::FormatDuration(drain)}, {"open_calls", "cancelled"}});
  }
  server->Shutdown(std::chrono::system_clock::now());
  server->Wait();
}

// Once nothing is served: every agent checkpointed and the store committed and closed; the
// exit status.
int CheckpointAndClose(Loaded loaded) {
  absl::Status checkpointed = loaded.manager->CheckpointAll();
  absl::Status flushed = loaded.store->Flush();
  loaded.manager.reset();
  loaded.store.reset();
  if (!checkpointed.ok()) return Fail(checkpointed);
  if (!flushed.ok()) return Fail(flushed);
  dynamem::ops::Log(dynamem::ops::LogLevel::kInfo, "stopped",
                    {{"checkpointed", "every session"}, {"committed", "the store"}});
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "dynamemd [--address HOST:PORT] [--db PATH] [--durability normal|full] ...: the dynamem "
      "daemon (see --helpfull for every flag)");
  absl::ParseCommandLine(argc, argv);
  absl::StatusOr<dynamem::ops::LogOptions> log_options = LogOptionsFromFlags();
  if (!log_options.ok()) return Refuse(log_options.status());
  dynamem::ops::ConfigureLogging(*log_options);
  if (const std::string backup = absl::GetFlag(FLAGS_restore_backup); !backup.empty()) {
    return RestoreBackup(backup);
  }
  const sigset_t signals = BlockDaemonSignals();
  absl::StatusOr<Access> access = AccessFromFlags();
  if (!access.ok()) return Refuse(access.status());

  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  if (absl::Status s = ApplyGrpcLimits(builder); !s.ok()) return Refuse(s);
  absl::StatusOr<dynamem::ReplicaPlace> replica_flags = ReplicaFromFlags();
  if (!replica_flags.ok()) return Refuse(replica_flags.status());
  absl::StatusOr<dynamem::server::StoreOptions> store_options = StoreOptionsFromFlags();
  if (!store_options.ok()) return Fail(store_options.status());
  // A place SetReplica recorded beside the database holds over unchanged flags.
  absl::StatusOr<dynamem::ReplicaPlace> starting_place =
      dynamem::server::StartingPlace(store_options->path, *replica_flags);
  if (!starting_place.ok()) return Fail(starting_place.status());
  const dynamem::ReplicaPlace replica = *starting_place;

  // The metrics endpoint answers from the start; the collectors join it once the sessions are
  // loaded. Every call is counted (and an error logged) whether or not it is served.
  dynamem::server::RpcMetrics rpc_metrics;
  dynamem::server::DaemonMetrics daemon_metrics;
  store_options->on_commit = [&daemon_metrics](absl::Duration commit, size_t rows) {
    daemon_metrics.OnCommit(commit, rows);
  };
  dynamem::ops::MetricsRegistry metrics;
  absl::StatusOr<std::unique_ptr<dynamem::ops::MetricsServer>> metrics_server =
      StartMetrics(&metrics);
  if (absl::IsInvalidArgument(metrics_server.status())) return Refuse(metrics_server.status());
  if (!metrics_server.ok()) return Fail(metrics_server.status());
  if (absl::GetFlag(FLAGS_check)) return CheckDatabase(*store_options);
  const int check_interval = absl::GetFlag(FLAGS_check_interval_s);
  if (check_interval < 0)
    return Refuse(absl::InvalidArgumentError("--check_interval_s must be >= 0"));
  absl::StatusOr<dynamem::server::SessionManagerOptions> manager_options =
      ManagerOptionsFromFlags();
  if (!manager_options.ok()) return Refuse(manager_options.status());

  const absl::Time start = absl::Now();
  std::unique_ptr<dynamem::server::DynamemService> service = MakeService(
      *access, *metrics_server != nullptr, start, replica, *replica_flags, store_options->path);
  absl::StatusOr<Listening> listening =
      StartServer(builder, access->address, *access, service.get(), &rpc_metrics);
  if (!listening.ok()) return Fail(listening.status());
  grpc::Server* const server = listening->server.get();
  absl::StatusOr<Loaded> loaded =
      LoadSessions(listening->address, *store_options, *manager_options);
  if (!loaded.ok()) {
    server->Shutdown(std::chrono::system_clock::now());
    return Fail(loaded.status());
  }
  ReportDamage(*loaded, store_options->path);
  service->Serve(loaded->manager.get());
  server->GetHealthCheckService()->SetServingStatus(kReadiness, true);
  daemon_metrics.Register(metrics, loaded->manager.get(), &rpc_metrics);
  AnnounceServing(*loaded, listening->address, *access, store_options->path, start, replica,
                  *replica_flags);
  absl::Notification stop_check;
  std::thread background_check =
      StartBackgroundCheck(loaded->manager.get(), check_interval, &stop_check);
  const int signal_number = AwaitStop(signals, *access);
  Drain(server, service.get(), loaded->manager.get(), signal_number);
  listening->server.reset();
  service.reset();  // the learning of the last answered steps runs here
  metrics_server->reset();
  stop_check.Notify();
  if (background_check.joinable()) background_check.join();
  return CheckpointAndClose(*std::move(loaded));
}
