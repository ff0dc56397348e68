#include "client/cli/session_commands.h"

#include <cmath>
#include <iostream>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "client/cli/csv.h"
#include "client/cli/flag_parser.h"
#include "client/cli/server_flags.h"
#include "client/cli/shard_commands.h"
#include "client/cli/train_simulators.h"
#include "client/lib/client.h"
#include "nlohmann/json.hpp"

namespace dynamem {
namespace {

constexpr char kErrors[] = "Any error prints one line on stderr and exits with status 2.";

std::string FormatTime(int64_t unix_micros) {
  return absl::FormatTime("%Y-%m-%dT%H:%M:%SZ", absl::FromUnixMicros(unix_micros),
                          absl::UTCTimeZone());
}

absl::Status RequireSession(const std::string& session) {
  return session.empty() ? absl::InvalidArgumentError("missing required flag --session")
                         : absl::OkStatus();
}

// ---------------------------------------------------------------------------------------------
// snapshot create | list | restore | delete (the group's table is SnapshotCommands)

absl::Status SnapshotCreate(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string session, name;
  FlagParser parser(path, "--session NAME --name SNAPSHOT [--server HOST:PORT]",
                    absl::StrCat("Takes a named, consistent copy of a session (its memory, "
                                 "agent and options).\n",
                                 kErrors));
  server.Register(&parser);
  parser.AddString("session", &session, "the session to copy", /*required=*/true);
  parser.AddString("name", &name, "the snapshot's name, unique among snapshots",
                   /*required=*/true);
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<v1::Snapshot> snapshot = (*client)->CreateSnapshot(SessionName(session), name);
  if (!snapshot.ok()) return snapshot.status();
  std::cout << "snapshot " << snapshot->name() << " of session " << snapshot->session_name() << ": "
            << snapshot->logged_transitions() << " transitions\n";
  return absl::OkStatus();
}

absl::Status SnapshotList(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  bool json = false;
  FlagParser parser(path, "[--server HOST:PORT] [--json]",
                    absl::StrCat("Lists the snapshots: name, id, session, transitions, creation "
                                 "time (UTC).\n",
                                 kErrors));
  server.Register(&parser);
  parser.AddBool("json", &json, "print one JSON object {\"snapshots\": [...]}");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<std::vector<v1::Snapshot>> snapshots = (*client)->ListSnapshots();
  if (!snapshots.ok()) return snapshots.status();
  if (json) {
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (const v1::Snapshot& s : *snapshots) {
      rows.push_back({{"name", s.name()},
                      {"id", s.id()},
                      {"session", s.session_name()},
                      {"logged_transitions", s.logged_transitions()},
                      {"created_unix_micros", s.created_unix_micros()}});
    }
    PrintJson({{"snapshots", std::move(rows)}});
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("%-24s %6s  %-24s %11s  %s\n", "name", "id", "session",
                               "transitions", "created");
  for (const v1::Snapshot& s : *snapshots) {
    std::cout << absl::StrFormat("%-24s %6d  %-24s %11d  %s\n", s.name(), s.id(), s.session_name(),
                                 s.logged_transitions(), FormatTime(s.created_unix_micros()));
  }
  return absl::OkStatus();
}

absl::Status SnapshotRestore(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string name, new_session, replace;
  FlagParser parser(
      path, "--name SNAPSHOT (--new-session NAME | --replace NAME) [--server HOST:PORT]",
      absl::StrCat("Restores a snapshot into a new session, or replaces an existing session's\n"
                   "memory, agent and options with it.\n",
                   kErrors));
  server.Register(&parser);
  parser.AddString("name", &name, "the snapshot", /*required=*/true);
  parser.AddString("new-session", &new_session, "restore into a new session of this name");
  parser.AddString("replace", &replace, "replace this existing session");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  if (new_session.empty() == replace.empty()) {
    return absl::InvalidArgumentError("give exactly one of --new-session and --replace");
  }
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<v1::Session> session =
      new_session.empty() ? (*client)->RestoreSnapshotInto(name, SessionName(replace))
                          : (*client)->RestoreSnapshot(name, new_session);
  if (!session.ok()) return session.status();
  std::cout << "restored snapshot " << name << " into session " << session->name() << "\n";
  return absl::OkStatus();
}

absl::Status SnapshotDelete(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string name;
  FlagParser parser(path, "--name SNAPSHOT [--server HOST:PORT]",
                    absl::StrCat("Deletes a snapshot.\n", kErrors));
  server.Register(&parser);
  parser.AddString("name", &name, "the snapshot", /*required=*/true);
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  if (absl::Status s = (*client)->DeleteSnapshot(name); !s.ok()) return s;
  std::cout << "deleted snapshot " << name << "\n";
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------------------------
// import --csv

// The header a transitions CSV must have for `options`; an `ending` column may follow it.
std::vector<std::string> TransitionHeader(const v1::SessionOptions& options) {
  const std::vector<std::string> names = StateNames(options);
  std::vector<std::string> header = names;
  header.push_back("action");
  header.push_back("reward");
  for (const std::string& name : names) header.push_back(absl::StrCat("next_", name));
  header.push_back("terminal");
  return header;
}

// One CSV row as a Transition (its ending from the column after terminal when the file has
// one); INVALID_ARGUMENT naming file, line and column.
absl::StatusOr<v1::Transition> ParseTransition(const CsvTable& csv, size_t r, int dims,
                                               int num_actions) {
  const std::vector<double>& row = csv.rows[r];
  const auto cell_error = [&](int c, const std::string& what) {
    return absl::InvalidArgumentError(
        absl::StrCat(csv.path, ": line ", csv.lines[r], ", column ", c + 1, " (", csv.header[c],
                     "): ", CsvWriter::FormatCell(row[c]), " ", what));
  };
  v1::Transition t;
  t.mutable_state()->Add(row.begin(), row.begin() + dims);
  const double action = row[dims];
  if (action != std::floor(action) || action < 0 || action >= num_actions) {
    return cell_error(dims, absl::StrCat("is not an action index in [0, ", num_actions, ")"));
  }
  t.set_action(static_cast<int>(action));
  t.set_reward(row[dims + 1]);
  t.mutable_next_state()->Add(row.begin() + dims + 2, row.begin() + 2 * dims + 2);
  const double terminal = row[2 * dims + 2];
  if (terminal != 0.0 && terminal != 1.0) return cell_error(2 * dims + 2, "is not 0 or 1");
  t.set_terminal(terminal == 1.0);
  if (static_cast<int>(row.size()) == 2 * dims + 4) {
    const double ending = row[2 * dims + 3];
    if (ending != 0.0 && ending != v1::ENDING_GOAL && ending != v1::ENDING_FAILURE) {
      return cell_error(2 * dims + 3, "is not 0 (not said), 1 (goal) or 2 (failure)");
    }
    if (ending != 0.0 && !t.terminal()) {
      return cell_error(2 * dims + 3, "says how an episode ended, but terminal is 0");
    }
    t.set_ending(static_cast<v1::Ending>(ending));
  }
  return t;
}

absl::Status ImportCsv(const Client& client, const std::string& session, const std::string& file,
                       const std::string& client_id, int batch) {
  absl::StatusOr<v1::Session> info = client.GetSession(SessionName(session));
  if (!info.ok()) return info.status();
  absl::StatusOr<CsvTable> csv = ReadCsv(file);
  if (!csv.ok()) return csv.status();
  const std::vector<std::string> header = TransitionHeader(info->options());
  for (size_t c = 0; c < header.size(); ++c) {
    if (c >= csv->header.size() || csv->header[c] != header[c]) {
      return absl::InvalidArgumentError(absl::StrCat(
          file, ": line 1, column ", c + 1, " is '", c < csv->header.size() ? csv->header[c] : "",
          "', expected '", header[c], "' (the header for session ", session, ": ",
          absl::StrJoin(header, ","), ")"));
    }
  }
  const bool with_ending =
      csv->header.size() == header.size() + 1 && csv->header.back() == "ending";
  if (csv->header.size() != header.size() && !with_ending) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": line 1 has ", csv->header.size(), " columns, expected ", header.size(), " (",
        absl::StrJoin(header, ","), ") or ", header.size() + 1, " with ending last"));
  }
  const int dims = info->options().state_size();
  std::vector<v1::Transition> transitions;
  for (size_t r = 0; r < csv->rows.size(); ++r) {
    absl::StatusOr<v1::Transition> t =
        ParseTransition(*csv, r, dims, info->options().actions_size());
    if (!t.ok()) return t.status();
    transitions.push_back(*std::move(t));
  }
  // A batch is numbered by its last row (from 1), so the client id's numbering says how many
  // rows of the file the session has taken, whatever --batch was: an import run again goes on
  // after them.
  absl::StatusOr<v1::ClientState> numbering = client.GetClient(SessionName(session), client_id);
  if (!numbering.ok()) return numbering.status();
  const uint64_t held = numbering->ingest_last_sequence();
  if (held > transitions.size()) {
    return absl::FailedPreconditionError(absl::StrCat(
        file, ": client id ", client_id, " has given session ", session, " ", held,
        " rows, more than the file's ", transitions.size(), ": it imported another file"));
  }
  absl::StatusOr<std::unique_ptr<IngestStream>> ingest =
      client.OpenIngest(SessionName(session), client_id);
  if (!ingest.ok()) return ingest.status();
  const auto prefixed = [&file](const absl::Status& s) {
    return absl::Status(s.code(), absl::StrCat(file, ": ", s.message()));
  };
  // The rows taken but not yet committed go again too, in batches that end where they did: the
  // session stores them only if it lost them meanwhile (a restart), else they are resends.
  const size_t durable = numbering->ingest_durable_sequence();
  int batches = 0;
  for (size_t begin = durable, size = 0; begin < transitions.size(); begin += size) {
    const size_t end = begin < held ? held : transitions.size();
    size = std::min(end - begin, static_cast<size_t>(batch));
    if (absl::Status s =
            (*ingest)->Send(begin + size, absl::MakeConstSpan(transitions).subspan(begin, size));
        !s.ok()) {
      return prefixed(s);
    }
    ++batches;
  }
  if (absl::Status s = (*ingest)->Close(); !s.ok()) return prefixed(s);
  std::cout << "stored " << (*ingest)->stored() << " of " << transitions.size()
            << " transitions from " << file << " in session " << session << " (client id "
            << client_id << ", " << batches << " batches";
  if (held > 0) std::cout << "; the first " << held << " rows were taken before";
  std::cout << ")\n";
  return absl::OkStatus();
}

}  // namespace

absl::Status RunSessions(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  bool json = false;
  std::string replicas;
  FlagParser parser(
      path, "[--server HOST:PORT | --replicas A,B,C] [--json]",
      absl::StrCat("Lists the sessions of dynamemd: name, id, algorithm, state "
                   "dimensions, number of actions, the model's k (as chosen), creation\n"
                   "time (UTC); of a quarantined session (found damaged: its calls answer\n"
                   "DATA_LOSS until `dynamem repair`), its name, id and what was found.\n"
                   "With --replicas, those of every replica of a fleet: name, id, "
                   "the replica holding it,\nits owner, and whether it is moving "
                   "there or quarantined (docs/scaling.md).\n",
                   kErrors));
  server.Register(&parser);
  parser.AddBool("json", &json, "print one JSON object {\"sessions\": [...]}");
  parser.AddString("replicas", &replicas, "HOST:PORT of every replica, in replica order");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  if (!replicas.empty()) {
    absl::StatusOr<std::vector<std::string>> list = ParseReplicaList("replicas", replicas);
    if (!list.ok()) return list.status();
    return PrintReplicaSessions(server, *list, json);
  }
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<std::vector<v1::Session>> sessions = (*client)->ListSessions();
  if (!sessions.ok()) return sessions.status();
  if (json) {
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (const v1::Session& s : *sessions) {
      if (s.has_quarantine()) {
        rows.push_back(
            {{"name", s.name()}, {"id", s.id()}, {"quarantined", s.quarantine().finding()}});
        continue;
      }
      rows.push_back({{"name", s.name()},
                      {"id", s.id()},
                      {"algorithm", AlgorithmName(s.options().agent().algorithm())},
                      {"state", StateNames(s.options())},
                      {"actions", s.options().actions_size()},
                      {"k", s.options().model().k()},
                      {"created_unix_micros", s.created_unix_micros()}});
    }
    PrintJson({{"sessions", std::move(rows)}});
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("%-24s %19s  %-10s %-28s %7s %5s  %s\n", "name", "id", "algorithm",
                               "state", "actions", "k", "created");
  for (const v1::Session& s : *sessions) {
    if (s.has_quarantine()) {
      std::cout << absl::StrFormat("%-24s %19d  quarantined: %s\n", s.name(), s.id(),
                                   s.quarantine().finding());
      continue;
    }
    std::cout << absl::StrFormat(
        "%-24s %19d  %-10s %-28s %7d %5d  %s\n", s.name(), s.id(),
        AlgorithmName(s.options().agent().algorithm()), absl::StrJoin(StateNames(s.options()), ","),
        s.options().actions_size(), s.options().model().k(), FormatTime(s.created_unix_micros()));
  }
  return absl::OkStatus();
}

absl::Status RunStats(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string session, client_id;
  bool json = false;
  FlagParser parser(
      path, "--session NAME [--client-id ID] [--server HOST:PORT] [--json]",
      absl::StrCat("Prints the counters of a session, one `name value` per line (see Stats in\n"
                   "proto/dynamem/v1/dynamem.proto): memory_samples, repeats, logged_transitions, "
                   "steps, episodes,\n"
                   "ingested, real_updates, model_updates, discarded, refused_updates,\n"
                   "estimated_bytes, daemon_estimated_bytes, memory_budget_bytes, mean_step_us,\n"
                   "max_step_us, epsilon, q_min, q_max, diverged (0 or 1; true in --json),\n"
                   "last_checkpoint_unix_micros. With --client-id, also that client's\n"
                   "numbering (GetClient): control_last_step, control_durable_step,\n"
                   "ingest_last_sequence, ingest_durable_sequence. --json prints one object.\n",
                   kErrors));
  server.Register(&parser);
  parser.AddString("session", &session, "the session's name", /*required=*/true);
  parser.AddString("client-id", &client_id, "a robot's or an importer's client id");
  parser.AddBool("json", &json, "print one JSON object");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<v1::Stats> stats = (*client)->GetStats(SessionName(session));
  if (!stats.ok()) return stats.status();
  std::vector<std::pair<const char*, uint64_t>> counts = {
      {"memory_samples", stats->memory_samples()},
      {"repeats", stats->repeats()},
      {"logged_transitions", stats->logged_transitions()},
      {"steps", stats->steps()},
      {"episodes", stats->episodes()},
      {"ingested", stats->ingested()},
      {"real_updates", stats->real_updates()},
      {"model_updates", stats->model_updates()},
      {"discarded", stats->discarded()},
      {"refused_updates", stats->refused_updates()},
      {"estimated_bytes", stats->estimated_bytes()},
      {"daemon_estimated_bytes", stats->daemon_estimated_bytes()},
      {"memory_budget_bytes", stats->memory_budget_bytes()}};
  if (!client_id.empty()) {
    absl::StatusOr<v1::ClientState> numbering =
        (*client)->GetClient(SessionName(session), client_id);
    if (!numbering.ok()) return numbering.status();
    counts.insert(counts.end(),
                  {{"control_last_step", numbering->control_last_step()},
                   {"control_durable_step", numbering->control_durable_step()},
                   {"ingest_last_sequence", numbering->ingest_last_sequence()},
                   {"ingest_durable_sequence", numbering->ingest_durable_sequence()}});
  }
  const std::pair<const char*, double> values[] = {{"mean_step_us", stats->mean_step_us()},
                                                   {"max_step_us", stats->max_step_us()},
                                                   {"epsilon", stats->epsilon()},
                                                   {"q_min", stats->q_min()},
                                                   {"q_max", stats->q_max()}};
  if (json) {
    nlohmann::ordered_json out = {{"session", session}};
    for (const auto& [name, value] : counts) out[name] = value;
    for (const auto& [name, value] : values) out[name] = value;
    out["diverged"] = stats->diverged();
    out["last_checkpoint_unix_micros"] = stats->last_checkpoint_unix_micros();
    PrintJson(out);
    return absl::OkStatus();
  }
  for (const auto& [name, value] : counts) std::cout << name << " " << value << "\n";
  for (const auto& [name, value] : values) std::cout << name << " " << value << "\n";
  std::cout << "diverged " << (stats->diverged() ? 1 : 0) << "\n";
  std::cout << "last_checkpoint_unix_micros " << stats->last_checkpoint_unix_micros() << "\n";
  return absl::OkStatus();
}

absl::Status RunLeadIn(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string session, target_text;
  bool json = false;
  FlagParser parser(
      path, "--session NAME --target X1,X2,... [--server HOST:PORT] [--json]",
      absl::StrCat(
          "Prints the lead-ins of a target state (thesis Algorithm 5): per action, the state\n"
          "predicted to lead to the target under it. CSV: action, then per state dimension\n"
          "NAME and pi_NAME (the interval half-width), then k and accepted (1 or 0); a lead-in\n"
          "without an answer has empty cells and its reason on stderr.\n",
          kErrors));
  server.Register(&parser);
  parser.AddString("session", &session, "the session's name", /*required=*/true);
  parser.AddString("target", &target_text, "the target state, comma-separated",
                   /*required=*/true);
  parser.AddBool("json", &json, "print one JSON object {\"lead_ins\": [...]}");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::vector<double>> target = ParseNumberList("target", target_text);
  if (!target.ok()) return target.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<v1::Session> info = (*client)->GetSession(SessionName(session));
  if (!info.ok()) return info.status();
  const std::vector<std::string> names = StateNames(info->options());
  if (target->size() != names.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--target has ", target->size(), " values, session ", session, " has ",
                     names.size(), " state dimensions (", absl::StrJoin(names, ", "), ")"));
  }
  absl::StatusOr<std::vector<v1::LeadIn>> lead_ins =
      (*client)->LeadIn(SessionName(session), *target);
  if (!lead_ins.ok()) return lead_ins.status();
  if (json) {
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (const v1::LeadIn& l : *lead_ins) {
      rows.push_back({{"action", l.action()},
                      {"verdict", v1::Verdict_Name(l.verdict())},
                      {"accepted", l.accepted()},
                      {"reason", l.reason()},
                      {"failed_output", l.failed_output()},
                      {"state", l.state()},
                      {"state_interval", l.state_interval()},
                      {"k", l.k()}});
    }
    PrintJson({{"lead_ins", std::move(rows)}});
    return absl::OkStatus();
  }
  std::vector<std::string> header = {"action"};
  for (const std::string& name : names) {
    header.push_back(name);
    header.push_back(absl::StrCat("pi_", name));
  }
  header.push_back("k");
  header.push_back("accepted");
  CsvWriter csv = CsvWriter::ForStream(stdout, header);
  for (const v1::LeadIn& l : *lead_ins) {
    std::vector<std::string> cells = {absl::StrCat(l.action())};
    const bool answered = l.verdict() != v1::VERDICT_NO_ANSWER;
    for (size_t d = 0; d < names.size(); ++d) {
      cells.push_back(answered ? CsvWriter::FormatCell(l.state(d), 17) : "");
      cells.push_back(answered ? CsvWriter::FormatCell(l.state_interval(d), 17) : "");
    }
    cells.push_back(absl::StrCat(answered ? l.k() : 0));
    cells.push_back(l.accepted() ? "1" : "0");
    csv.TextRow(cells);
    if (!answered) std::cerr << "action " << l.action() << ": no answer: " << l.reason() << "\n";
  }
  return csv.Close();
}

absl::Status RunRepair(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string session;
  FlagParser parser(
      path, "--session NAME [--server HOST:PORT]",
      absl::StrCat("Repairs a quarantined session (its stored content damaged: the daemon answers\n"
                   "SESSION_QUARANTINED): drops its log from the first damaged row on, a\n"
                   "damaged checkpoint and damaged client watermarks, says how much, and serves\n"
                   "it again. Restoring a snapshot into it (snapshot restore --replace) keeps\n"
                   "nothing of the damaged content instead.\n",
                   kErrors));
  server.Register(&parser);
  parser.AddString("session", &session, "the quarantined session", /*required=*/true);
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<v1::RepairSessionResponse> repaired =
      (*client)->RepairSession(SessionName(session));
  if (!repaired.ok()) return repaired.status();
  std::cout << "repaired session " << session << " (" << repaired->finding() << "): kept "
            << repaired->kept_transitions() << " transitions, dropped "
            << repaired->dropped_transitions() << " transitions, "
            << (repaired->dropped_agent_state() ? "the agent state" : "no agent state") << ", "
            << repaired->dropped_client_watermarks() << " client watermarks\n";
  return absl::OkStatus();
}

absl::Status RunExport(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string session, file;
  FlagParser parser(
      path, "--session NAME --out FILE [--server HOST:PORT]",
      absl::StrCat("Writes a session (options, agent state, every transition) to FILE, the\n"
                   "format of client/lib/session_file.h; `dynamem import --file FILE` reads it\n"
                   "into a new session. FILE is written through FILE.tmp, so it is complete or\n"
                   "untouched.\n",
                   kErrors));
  server.Register(&parser);
  parser.AddString("session", &session, "the session to export", /*required=*/true);
  parser.AddString("out", &file, "the file to write", /*required=*/true);
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<uint64_t> written = (*client)->Export(SessionName(session), file);
  if (!written.ok()) return written.status();
  std::cout << "wrote " << file << ": session " << session << ", " << *written << " transitions\n";
  return absl::OkStatus();
}

absl::Status RunImport(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string session, csv, file, client_id;
  int batch = 1000;
  FlagParser parser(
      path, "(--csv FILE --session NAME | --file FILE [--session NEW]) [--server HOST:PORT]",
      absl::StrCat(
          "--csv: adds the transitions of a CSV file to the existing session NAME over the\n"
          "Ingest stream. Its header names the session's state dimensions S..., then action,\n"
          "reward, next_S... and terminal (e.g. theta,omega,action,reward,next_theta,next_omega,\n"
          "terminal); action is an index into the session's actions, terminal 0 or 1. A last\n"
          "column ending may say how an episode ended: 0 not said, 1 in a goal, 2 by a failure\n"
          "(nonzero only where terminal is 1); without it no ending is said. Batches\n"
          "are numbered by row under --client-id: importing the file again under the same id\n"
          "(with any --batch) goes on after the rows the session has taken, so an interrupted\n"
          "import can simply be repeated.\n"
          "--file: reads a file of `dynamem export` into a new session, called NEW or, without\n"
          "--session, by the name in the file.\n",
          kErrors));
  server.Register(&parser);
  parser.AddString("csv", &csv, "CSV of transitions to add to --session");
  parser.AddString("file", &file, "export file to read into a new session");
  parser.AddString("session", &session, "the session (with --csv) or the new one (--file)");
  parser.AddString("client-id", &client_id,
                   "with --csv: names the batches for deduplication; empty: unique to this run");
  parser.AddInt("batch", &batch, "with --csv: transitions per batch", NumericRange::AtLeast(1));
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  if (csv.empty() == file.empty()) {
    return absl::InvalidArgumentError("give exactly one of --csv and --file");
  }
  if (!csv.empty()) {
    if (absl::Status s = RequireSession(session); !s.ok()) return s;
  } else if (!client_id.empty()) {
    return absl::InvalidArgumentError("--client-id applies to --csv only");
  }
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  if (!csv.empty()) {
    return ImportCsv(**client, session, csv,
                     client_id.empty() ? UniqueClientId("dynamem-import") : client_id, batch);
  }
  absl::StatusOr<v1::Session> imported = (*client)->Import(file, session);
  if (!imported.ok()) return imported.status();
  std::cout << "imported " << file << " as session " << imported->name() << "\n";
  return absl::OkStatus();
}

std::vector<Command> SnapshotCommands() {
  return {
      {"create", "take a named copy of a session", SnapshotCreate},
      {"list", "list the snapshots", SnapshotList},
      {"restore", "restore a snapshot into a new session or over an existing one", SnapshotRestore},
      {"delete", "delete a snapshot", SnapshotDelete},
  };
}

absl::Status RunBackup(const std::string& path, absl::Span<const std::string> args) {
  ServerFlags server;
  std::string file;
  FlagParser parser(
      path, "--out FILE [--server HOST:PORT]",
      absl::StrCat("Writes a consistent copy of the daemon's whole database (every session,\n"
                   "snapshot and checkpoint, as of the call) to FILE, taken by SQLite's online\n"
                   "backup API while the daemon serves. FILE is checked against the checksum the\n"
                   "daemon sends, written through FILE.tmp and fsynced: complete or untouched.\n"
                   "`dynamemd --restore_backup FILE --db PATH` installs it. Needs the admin role\n"
                   "on every session.\n",
                   kErrors));
  server.Register(&parser);
  parser.AddString("out", &file, "the file to write", /*required=*/true);
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<std::unique_ptr<Client>> client = server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<v1::BackupTrailer> trailer = (*client)->Backup(file);
  if (!trailer.ok()) return trailer.status();
  std::cout << "wrote " << file << ": " << trailer->size_bytes() << " bytes, xxh3 "
            << absl::StrFormat("%016x", trailer->xxh3_64()) << "\n";
  return absl::OkStatus();
}

}  // namespace dynamem
