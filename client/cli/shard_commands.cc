#include "client/cli/shard_commands.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <random>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/cli/flag_parser.h"
#include "client/lib/client.h"
#include "google/protobuf/util/message_differencer.h"
#include "nlohmann/json.hpp"
#include "proto/convert/replica.h"
#include "proto/convert/status_details.h"

namespace dynamem {
namespace {

absl::StatusOr<std::unique_ptr<Client>> ConnectTo(const ServerFlags& flags,
                                                  const std::string& address) {
  ServerFlags replica = flags;
  replica.server = address;
  absl::StatusOr<std::unique_ptr<Client>> client = replica.Connect();
  if (!client.ok()) return Prefixed(absl::StrCat("replica ", address, ": "), client.status());
  return client;
}

// One replica of the list: its address and its client.
struct Replica {
  std::string address;
  std::unique_ptr<Client> client;
};

absl::StatusOr<std::vector<Replica>> ConnectAll(const ServerFlags& flags,
                                                const std::vector<std::string>& addresses) {
  std::vector<Replica> replicas;
  for (const std::string& address : addresses) {
    absl::StatusOr<std::unique_ptr<Client>> client = ConnectTo(flags, address);
    if (!client.ok()) return client.status();
    replicas.push_back({address, *std::move(client)});
  }
  return replicas;
}

// A session to move from replica `from` to replica `to` of the new list.
struct Move {
  std::string name;
  uint32_t from;
  uint32_t to;
};

// `samples` queries drawn from the session's state box and actions, the same for a name.
std::vector<v1::PredictQuery> SampleQueries(const v1::Session& session, int samples) {
  std::mt19937_64 random(Crc32Of(session.name()));
  std::vector<v1::PredictQuery> queries(samples);
  for (v1::PredictQuery& query : queries) {
    for (const v1::StateDimension& d : session.options().state()) {
      query.add_state(std::uniform_real_distribution<double>(d.lower(), d.upper())(random));
    }
    query.set_action(static_cast<int>(std::uniform_int_distribution<int>(
        0, std::max(0, session.options().actions_size() - 1))(random)));
  }
  return queries;
}

// The mover's steps; every one of them may run again after an interruption. The replicas are
// the new list's `count` followed by those leaving the fleet.
class Rebalancer {
 public:
  Rebalancer(std::vector<Replica> replicas, uint32_t count, std::string work_dir, int samples)
      : replicas_(std::move(replicas)),
        count_(count),
        work_dir_(std::move(work_dir)),
        samples_(samples) {}

  // Every replica takes its place in the new list (SetReplica), a leaving one the place that
  // owns nothing (index = count); from then on each refuses to change the sessions it no
  // longer owns.
  absl::Status Place() {
    const uint32_t count = count_;
    for (uint32_t i = 0; i < replicas_.size(); ++i) {
      const uint32_t index = std::min(i, count);
      absl::StatusOr<v1::Replica> was = replicas_[i].client->GetReplica();
      if (!was.ok()) return AtReplica(i, was.status());
      if (was->count() == count && was->index() == index) continue;
      v1::Replica place;
      place.set_count(count);
      place.set_index(index);
      if (absl::StatusOr<v1::Replica> s = replicas_[i].client->SetReplica(place); !s.ok()) {
        return AtReplica(i, s.status());
      }
      std::cout << "replica " << i << " (" << replicas_[i].address << "): was " << was->index()
                << " of " << was->count() << ", now "
                << (i < count ? absl::StrCat(i, " of ", count) : std::string("leaving")) << "\n";
    }
    return absl::OkStatus();
  }

  // The sessions held by a replica that does not own them (every one a leaving replica holds).
  absl::StatusOr<std::vector<Move>> Plan() {
    std::vector<Move> moves;
    const uint32_t count = count_;
    for (uint32_t i = 0; i < replicas_.size(); ++i) {
      absl::StatusOr<std::vector<v1::Session>> sessions = replicas_[i].client->ListSessions();
      if (!sessions.ok()) return AtReplica(i, sessions.status());
      for (const v1::Session& s : *sessions) {
        if (const uint32_t owner = OwnerOf(s.name(), count); owner != i) {
          moves.push_back({s.name(), i, owner});
        }
      }
    }
    return moves;
  }

  // A verified copy of the session on its new owner: the same logged transitions as the
  // source, which no longer changes, and the same predictions at a sample of queries. A copy
  // left by an earlier run counts once it holds at least as many (its clients may have gone
  // on there).
  absl::Status Copy(const Move& move) {
    constexpr int kAttempts = 5;
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      absl::StatusOr<v1::Stats> source = From(move).GetStats(SessionName(move.name));
      if (!source.ok()) return AtReplica(move.from, source.status());
      absl::StatusOr<v1::Stats> target = To(move).GetStats(SessionName(move.name));
      if (target.ok() && target->logged_transitions() > source->logged_transitions()) {
        return absl::OkStatus();
      }
      if (target.ok() && target->logged_transitions() == source->logged_transitions()) {
        return SamePredictions(move);
      }
      if (target.ok()) {
        // A copy the source outgrew (steps that were in flight when the replica stopped
        // serving it): made again.
        if (absl::Status s = To(move).DeleteSession(SessionName(move.name)); !s.ok()) {
          return AtReplica(move.to, s);
        }
      } else if (!absl::IsNotFound(target.status())) {
        return AtReplica(move.to, target.status());
      }
      const std::string file = (std::filesystem::path(work_dir_) /
                                absl::StrCat("rebalance-", Crc32Of(move.name), ".dynamem"))
                                   .string();
      if (absl::StatusOr<uint64_t> n = From(move).Export(SessionName(move.name), file); !n.ok()) {
        return AtReplica(move.from, n.status());
      }
      absl::StatusOr<v1::Session> imported = To(move).Import(file, move.name);
      std::filesystem::remove(file);
      if (!imported.ok() && !absl::IsAlreadyExists(imported.status())) {
        return AtReplica(move.to, imported.status());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100 * attempt));
    }
    return absl::AbortedError(absl::StrCat("session '", move.name, "' kept changing on replica ",
                                           move.from, " during ", kAttempts, " copies"));
  }

  // The source's copy deleted once the new owner holds the session.
  absl::Status Finish(const Move& move) {
    if (absl::StatusOr<v1::Session> s = To(move).GetSession(SessionName(move.name)); !s.ok()) {
      return AtReplica(move.to, s.status());
    }
    // Gone already (an earlier run deleted it): the source no longer holds the name.
    absl::Status s = From(move).DeleteSession(SessionName(move.name));
    if (!s.ok() && ReasonOf(s) != reason::kWrongReplica) return AtReplica(move.from, s);
    return absl::OkStatus();
  }

  // OK once every leaving replica holds no session; FAILED_PRECONDITION naming the first that
  // still holds some.
  absl::Status LeavingEmpty() {
    for (uint32_t i = count_; i < replicas_.size(); ++i) {
      absl::StatusOr<std::vector<v1::Session>> sessions = replicas_[i].client->ListSessions();
      if (!sessions.ok()) return AtReplica(i, sessions.status());
      if (!sessions->empty()) {
        return AtReplica(i, absl::FailedPreconditionError(
                                absl::StrCat("still holds ", sessions->size(), " sessions (first '",
                                             sessions->front().name(), "'): run rebalance again")));
      }
      std::cout << "replica " << i << " (" << replicas_[i].address
                << ") holds no session: it can be stopped\n";
    }
    return absl::OkStatus();
  }

 private:
  const Client& From(const Move& move) const { return *replicas_[move.from].client; }
  const Client& To(const Move& move) const { return *replicas_[move.to].client; }
  absl::Status AtReplica(uint32_t i, const absl::Status& status) const {
    return Prefixed(absl::StrCat("replica ", i, " (", replicas_[i].address, "): "), status);
  }

  absl::Status SamePredictions(const Move& move) {
    absl::StatusOr<v1::Session> session = From(move).GetSession(SessionName(move.name));
    if (!session.ok()) return AtReplica(move.from, session.status());
    const std::vector<v1::PredictQuery> queries = SampleQueries(*session, samples_);
    absl::StatusOr<std::vector<v1::Prediction>> before =
        From(move).Predict(SessionName(move.name), queries);
    if (!before.ok()) return AtReplica(move.from, before.status());
    absl::StatusOr<std::vector<v1::Prediction>> after =
        To(move).Predict(SessionName(move.name), queries);
    if (!after.ok()) return AtReplica(move.to, after.status());
    for (size_t q = 0; q < queries.size(); ++q) {
      if (!google::protobuf::util::MessageDifferencer::Equals((*before)[q], (*after)[q])) {
        return absl::DataLossError(absl::StrCat(
            "session '", move.name, "': replica ", move.to, "'s copy predicts otherwise than ",
            "replica ", move.from, "'s at query ", q, "; both copies are kept"));
      }
    }
    return absl::OkStatus();
  }

  std::vector<Replica> replicas_;
  const uint32_t count_;  // the new list's; replicas_ beyond it are leaving
  const std::string work_dir_;
  const int samples_;
};

}  // namespace

absl::StatusOr<std::vector<std::string>> ParseReplicaList(absl::string_view flag,
                                                          absl::string_view text) {
  std::vector<std::string> replicas = absl::StrSplit(text, ',');
  for (size_t i = 0; i < replicas.size(); ++i) {
    if (replicas[i].empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--", flag, ": entry ", i + 1, " is empty (HOST:PORT,HOST:PORT,...)"));
    }
  }
  if (replicas.size() > kMaxReplicas) {
    return absl::InvalidArgumentError(
        absl::StrCat("--", flag, ": at most ", kMaxReplicas, " replicas, got ", replicas.size()));
  }
  return replicas;
}

absl::Status PrintReplicaSessions(const ServerFlags& server,
                                  const std::vector<std::string>& replicas, bool json) {
  const uint32_t count = static_cast<uint32_t>(replicas.size());
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  std::vector<std::string> unreachable;
  if (!json) {
    std::cout << absl::StrFormat("%-24s %19s  %7s  %-21s %5s  %s\n", "name", "id", "replica",
                                 "address", "owner", "state");
  }
  for (uint32_t i = 0; i < count; ++i) {
    absl::StatusOr<std::unique_ptr<Client>> client = ConnectTo(server, replicas[i]);
    absl::StatusOr<std::vector<v1::Session>> sessions =
        client.ok() ? (*client)->ListSessions() : client.status();
    if (!sessions.ok()) {
      unreachable.push_back(absl::StrCat(replicas[i], " (", sessions.status().message(), ")"));
      continue;
    }
    for (const v1::Session& s : *sessions) {
      const uint32_t owner = OwnerOf(s.name(), count);
      const char* state = s.has_quarantine() ? "quarantined" : owner == i ? "owned" : "moving";
      if (json) {
        rows.push_back({{"name", s.name()},
                        {"id", s.id()},
                        {"replica", i},
                        {"address", replicas[i]},
                        {"owner", owner},
                        {"state", state}});
      } else {
        std::cout << absl::StrFormat("%-24s %19d  %7d  %-21s %5d  %s\n", s.name(), s.id(), i,
                                     replicas[i], owner, state);
      }
    }
  }
  if (json) PrintJson({{"sessions", std::move(rows)}, {"unreachable", unreachable}});
  if (!unreachable.empty()) {
    return absl::UnavailableError(
        absl::StrCat("replicas that did not answer: ", absl::StrJoin(unreachable, "; ")));
  }
  return absl::OkStatus();
}

namespace {

// What `dynamem rebalance` was asked to do, from its flags.
struct RebalanceFlags {
  ServerFlags server;
  std::vector<std::string> addresses;  // the new list, then the leaving replicas
  uint32_t count = 0;                  // the new list's length
  std::string switch_command;
  std::string work_dir = std::filesystem::temp_directory_path().string();
  int samples = 16;
  double settle_seconds = 35;
};

// The flags of `dynamem rebalance`; nullopt for --help (printed).
absl::StatusOr<std::optional<RebalanceFlags>> ParseRebalanceFlags(
    const std::string& path, absl::Span<const std::string> args) {
  RebalanceFlags flags;
  std::string replica_list, leaving_list;
  FlagParser parser(
      path,
      "--replicas A,B,C[,D] [--leaving E,F] [--switch-command CMD] [--work-dir DIR] "
      "[--samples N]",
      "Moves every session whose owner changes under the replica list --replicas (the\n"
      "current list, with the new replicas appended, or its first replicas when the fleet\n"
      "shrinks, the others given as --leaving; replica i owns the sessions whose name's\n"
      "CRC-32 modulo the list's length is i, docs/scaling.md):\n"
      "  1. every replica is told its place in the new list (a leaving one owns nothing);\n"
      "     from then on the sessions it holds but no longer owns answer UNAVAILABLE\n"
      "     (SESSION_MOVING) to their clients;\n"
      "  2. each of them is exported, imported into its new owner and verified there (the\n"
      "     same logged transitions, the same predictions at --samples queries);\n"
      "  3. --switch-command runs (it points the proxy at the new list; it must exit 0);\n"
      "  4. after --settle-seconds, in which the proxy's old processes end (until then they\n"
      "     route by the old list, to the old copies, which answer SESSION_MOVING), the old\n"
      "     copies are deleted;\n"
      "  5. each leaving replica is checked to hold no session: it can then be stopped.\n"
      "Interrupted, it can be run again with the same list: it goes on from where it stood.\n"
      "Any error prints one line on stderr and exits with status 2; nothing is deleted\n"
      "before its copy is verified.");
  flags.server.Register(&parser);
  parser.AddString("replicas", &replica_list, "HOST:PORT of every replica, in replica order",
                   /*required=*/true);
  parser.AddString("leaving", &leaving_list,
                   "HOST:PORT of the replicas that leave the fleet, in replica order after "
                   "--replicas (default: none)");
  parser.AddString("switch-command", &flags.switch_command,
                   "shell command run after the copies, before the old ones are deleted "
                   "(default: none)");
  parser.AddString("work-dir", &flags.work_dir, "folder for the export files while they move");
  parser.AddDouble("settle-seconds", &flags.settle_seconds,
                   "seconds between the switch and the deletions: longer than the proxy's "
                   "hard-stop-after (deploy/haproxy: 30)",
                   NumericRange{0.0, 3600.0});
  parser.AddInt("samples", &flags.samples, "predictions compared per moved session",
                NumericRange{0.0, 10000.0});
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok()) return run.status();
  if (!*run) return std::nullopt;
  absl::StatusOr<std::vector<std::string>> addresses = ParseReplicaList("replicas", replica_list);
  if (!addresses.ok()) return addresses.status();
  flags.count = static_cast<uint32_t>(addresses->size());
  if (!leaving_list.empty()) {
    absl::StatusOr<std::vector<std::string>> leaving = ParseReplicaList("leaving", leaving_list);
    if (!leaving.ok()) return leaving.status();
    addresses->insert(addresses->end(), leaving->begin(), leaving->end());
  }
  flags.addresses = *std::move(addresses);
  return flags;
}

}  // namespace

absl::Status RunRebalance(const std::string& path, absl::Span<const std::string> args) {
  absl::StatusOr<std::optional<RebalanceFlags>> flags = ParseRebalanceFlags(path, args);
  if (!flags.ok() || !flags->has_value()) return flags.status();
  const RebalanceFlags& f = **flags;
  absl::StatusOr<std::vector<Replica>> replicas = ConnectAll(f.server, f.addresses);
  if (!replicas.ok()) return replicas.status();

  Rebalancer rebalancer(*std::move(replicas), f.count, f.work_dir, f.samples);
  if (absl::Status s = rebalancer.Place(); !s.ok()) return s;
  absl::StatusOr<std::vector<Move>> moves = rebalancer.Plan();
  if (!moves.ok()) return moves.status();
  std::cout << moves->size() << " sessions to move\n";
  for (const Move& move : *moves) {
    if (absl::Status s = rebalancer.Copy(move); !s.ok()) return s;
    std::cout << "copied " << move.name << ": replica " << move.from << " -> " << move.to << "\n";
  }
  if (!f.switch_command.empty()) {
    std::cout << std::flush;
    if (const int status = std::system(f.switch_command.c_str()); status != 0) {
      return absl::FailedPreconditionError(absl::StrCat(
          "--switch-command exited with status ", status,
          "; the copies are made, the old ones kept: run rebalance again once it works"));
    }
  }
  if (!moves->empty()) {
    std::cout << "waiting " << f.settle_seconds << " s for the proxy's old processes" << std::endl;
    std::this_thread::sleep_for(std::chrono::duration<double>(f.settle_seconds));
  }
  for (const Move& move : *moves) {
    if (absl::Status s = rebalancer.Finish(move); !s.ok()) return s;
    std::cout << "moved " << move.name << ": replica " << move.from << " -> " << move.to << "\n";
  }
  return rebalancer.LeavingEmpty();
}

}  // namespace dynamem
