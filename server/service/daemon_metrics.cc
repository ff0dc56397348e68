#include "server/service/daemon_metrics.h"

#include <memory>
#include <string>
#include <vector>

#include "absl/time/clock.h"

namespace dynamem::server {
namespace {

// One family per SessionStats counter, labelled by session name.
struct SessionCounter {
  const char* name;
  const char* type;
  const char* help;
  double (*value)(const SessionStats&);
};

constexpr SessionCounter kSessionCounters[] = {
    {"dynamem_session_memory_samples", "gauge", "Transitions in the session's model memory.",
     [](const SessionStats& s) { return static_cast<double>(s.memory_samples); }},
    {"dynamem_session_logged_transitions", "gauge", "Transitions in the session's durable log.",
     [](const SessionStats& s) { return static_cast<double>(s.logged_transitions); }},
    {"dynamem_session_steps_total", "counter", "Control steps the session learned.",
     [](const SessionStats& s) { return static_cast<double>(s.steps); }},
    {"dynamem_session_episodes_total", "counter", "Episodes the session's clients ended.",
     [](const SessionStats& s) { return static_cast<double>(s.episodes); }},
    {"dynamem_session_ingested_total", "counter", "Transitions ingested without control.",
     [](const SessionStats& s) { return static_cast<double>(s.ingested); }},
    {"dynamem_session_real_updates_total", "counter", "Value updates from real transitions.",
     [](const SessionStats& s) { return static_cast<double>(s.real_updates); }},
    {"dynamem_session_model_updates_total", "counter",
     "Value updates from the model's answers (planning).",
     [](const SessionStats& s) { return static_cast<double>(s.model_updates); }},
    {"dynamem_session_discarded_answers_total", "counter",
     "Model answers discarded for an interval over its limit.",
     [](const SessionStats& s) { return static_cast<double>(s.discarded); }},
    {"dynamem_session_refused_updates_total", "counter",
     "Value updates refused because a weight would have left the finite doubles (divergence).",
     [](const SessionStats& s) { return static_cast<double>(s.refused_updates); }},
};

std::vector<double> RowBuckets() {
  return {1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, 20000, 50000};
}

void CollectSessions(SessionManager& manager, ops::Exposition& out) {
  const std::vector<std::shared_ptr<Session>> sessions = manager.List();
  std::vector<SessionStats> stats;
  stats.reserve(sessions.size());
  for (const std::shared_ptr<Session>& session : sessions) stats.push_back(session->Stats());
  out.Family("dynamem_sessions", "gauge", "Sessions the daemon holds.");
  out.Sample("dynamem_sessions", {}, static_cast<double>(sessions.size()));
  for (const SessionCounter& counter : kSessionCounters) {
    out.Family(counter.name, counter.type, counter.help);
    for (size_t i = 0; i < sessions.size(); ++i) {
      out.Sample(counter.name, {{"session", sessions[i]->name()}}, counter.value(stats[i]));
    }
  }
  out.Family("dynamem_session_stopped", "gauge",
             "1 while a failed commit keeps the session stopped until it is reloaded.");
  for (const std::shared_ptr<Session>& session : sessions) {
    out.Sample("dynamem_session_stopped", {{"session", session->name()}},
               session->store_fault().ok() ? 0 : 1);
  }
  out.Family("dynamem_sessions_quarantined", "gauge",
             "Sessions not served because their stored content is damaged (docs/reliability.md).");
  out.Sample("dynamem_sessions_quarantined", {}, static_cast<double>(manager.Quarantined().size()));
  const SessionManager::CheckCounters checks = manager.check_counters();
  out.Family("dynamem_checks_total", "counter",
             "Background checks of the database completed (--check_interval_s).");
  out.Sample("dynamem_checks_total", {}, static_cast<double>(checks.checks));
  out.Family("dynamem_check_findings_total", "counter",
             "Findings of the background checks, summed (each is logged as check_finding).");
  out.Sample("dynamem_check_findings_total", {}, static_cast<double>(checks.findings));
  out.Family("dynamem_check_quarantined_total", "counter",
             "Served sessions the background checks quarantined.");
  out.Sample("dynamem_check_quarantined_total", {}, static_cast<double>(checks.quarantined));
  out.Family("dynamem_memory_estimated_bytes", "gauge",
             "The estimated bytes of every session's samples, trees and weights together.");
  out.Sample("dynamem_memory_estimated_bytes", {}, static_cast<double>(manager.EstimatedBytes()));
  out.Family("dynamem_memory_budget_bytes", "gauge",
             "The daemon's memory budget (--memory_budget_bytes); 0: none.");
  out.Sample("dynamem_memory_budget_bytes", {}, static_cast<double>(manager.memory_budget_bytes()));
}

}  // namespace

DaemonMetrics::DaemonMetrics()
    : start_(absl::Now()), commit_seconds_(ops::LatencyBuckets()), commit_rows_(RowBuckets()) {}

void DaemonMetrics::OnCommit(absl::Duration commit, size_t rows) {
  commit_seconds_.Observe(absl::ToDoubleSeconds(commit));
  commit_rows_.Observe(static_cast<double>(rows));
}

void DaemonMetrics::Register(ops::MetricsRegistry& registry, SessionManager* manager,
                             const RpcMetrics* rpc) {
  registry.Add([rpc](ops::Exposition& out) { rpc->Collect(out); });
  registry.Add([manager](ops::Exposition& out) { CollectSessions(*manager, out); });
  registry.Add([this, manager](ops::Exposition& out) {
    out.Family("dynamem_store_commit_seconds", "histogram",
               "How long each group commit of the SQLite store took.");
    out.Histogram("dynamem_store_commit_seconds", {}, commit_seconds_.Read());
    out.Family("dynamem_store_commit_rows", "histogram",
               "Transitions per group commit of the SQLite store.");
    out.Histogram("dynamem_store_commit_rows", {}, commit_rows_.Read());
    out.Family("dynamem_checkpoint_seconds", "histogram",
               "How long each agent checkpoint took (cut and store).");
    out.Histogram("dynamem_checkpoint_seconds", {}, manager->checkpoint_seconds().Read());
  });
  registry.Add([this](ops::Exposition& out) {
    out.Family("process_resident_memory_bytes", "gauge", "Resident memory size in bytes.");
    out.Sample("process_resident_memory_bytes", {}, static_cast<double>(ops::ResidentBytes()));
    out.Family("process_start_time_seconds", "gauge",
               "Start time of the process since the Unix epoch in seconds.");
    out.Sample("process_start_time_seconds", {}, absl::ToUnixMicros(start_) / 1e6);
  });
}

}  // namespace dynamem::server
