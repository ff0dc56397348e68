#include "server/session/session_manager.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <map>
#include <new>
#include <string>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "proto/convert/status_details.h"
#include "proto/convert/stored_options.h"
#include "server/ops/log.h"

namespace dynamem::server {
namespace {

constexpr uint32_t kExportFormatVersion = 1;

// The store's NOT_FOUND of a snapshot, in the request's terms.
absl::Status SnapshotError(absl::Status status) {
  if (!absl::IsNotFound(status)) return status;
  return WithReason(Prefixed("snapshot: ", status), reason::kSnapshotNotFound);
}

// The answer of a call on a quarantined session; `field` names the reference.
absl::Status QuarantineError(const QuarantinedSession& q, absl::string_view field) {
  return WithReason(
      absl::DataLossError(absl::StrCat(
          field, ": session '", q.name, "' is quarantined, its stored content is damaged (",
          q.finding.message(),
          "); it is kept unchanged until a snapshot is restored into it (replace) or it is "
          "deleted")),
      reason::kSessionQuarantined);
}

// INVALID_ARGUMENT naming `field` (options.agent.planning.time_us) past the daemon's bound.
absl::Status CheckPlanningTime(const SessionConfig& config, absl::Duration max,
                               absl::string_view field) {
  if (!config.agent.has_value()) return absl::OkStatus();
  const double seconds = config.agent->td.planning.max_seconds;
  if (!std::isfinite(seconds) || seconds <= absl::ToDoubleSeconds(max)) return absl::OkStatus();
  return InvalidField(
      field, absl::StrCat("must be at most ", absl::ToDoubleMicroseconds(max),
                          " on this daemon (--max_planning_time_us), got ", seconds * 1e6));
}

SnapshotInfo InfoOf(const SnapshotRecord& r) {
  return {static_cast<uint64_t>(r.id), r.name, r.session_name, static_cast<uint64_t>(r.log_size),
          r.created_unix_micros};
}

// The store keys a client's numbering "c:" + client_id for its Control steps and "i:" +
// client_id for its Ingest batches.
std::vector<ClientMark> MarksOf(const ClientWatermarks& watermarks) {
  std::map<std::string, ClientMark> by_client;
  for (const auto& [key, seq] : watermarks) {
    ClientMark& mark = by_client[key.substr(2)];
    mark.client_id = key.substr(2);
    if (absl::StartsWith(key, "c:")) mark.control_step = static_cast<uint64_t>(seq);
    if (absl::StartsWith(key, "i:")) mark.ingest_sequence = static_cast<uint64_t>(seq);
  }
  std::vector<ClientMark> marks;
  for (auto& [client, mark] : by_client) marks.push_back(std::move(mark));
  return marks;
}

ClientWatermarks WatermarksOf(const std::vector<ClientMark>& marks) {
  ClientWatermarks watermarks;
  for (const ClientMark& mark : marks) {
    if (mark.control_step > 0) {
      watermarks.emplace_back("c:" + mark.client_id, static_cast<int64_t>(mark.control_step));
    }
    if (mark.ingest_sequence > 0) {
      watermarks.emplace_back("i:" + mark.client_id, static_cast<int64_t>(mark.ingest_sequence));
    }
  }
  return watermarks;
}

// A restore's answer when the snapshot's content does not make a session.
absl::Status SnapshotUnusable(absl::string_view snapshot, const absl::Status& status) {
  if (absl::IsResourceExhausted(status)) return status;
  return absl::DataLossError(
      absl::StrCat("snapshot '", snapshot, "' is unusable: ", status.message()));
}

// One line of the event log about `session`: its name and id, then `more`.
void LogSession(ops::LogLevel level, absl::string_view event, const Session& session,
                std::initializer_list<ops::LogField> more = {}) {
  std::vector<ops::LogField> fields = {{"session", session.name()},
                                       {"id", absl::StrCat(session.id())}};
  fields.insert(fields.end(), more.begin(), more.end());
  ops::Log(level, event, fields);
}

}  // namespace

absl::StatusOr<std::unique_ptr<SessionManager>> SessionManager::Open(
    Store* store, const SessionManagerOptions& options) {
  if (!(options.checkpoint_interval > absl::ZeroDuration())) {
    return absl::InvalidArgumentError("checkpoint interval must be > 0");
  }
  if (!(options.max_planning_time > absl::ZeroDuration())) {
    return absl::InvalidArgumentError("max_planning_time must be > 0");
  }
  if (absl::Status s = options.capacity.Validate(); !s.ok()) return s;
  std::unique_ptr<SessionManager> manager(new SessionManager(store, options));
  absl::StatusOr<std::vector<SessionRecord>> records = store->ListSessions();
  if (!records.ok()) return records.status();
  for (const SessionRecord& record : *records) {
    absl::StatusOr<std::unique_ptr<Session>> session =
        record.damage.ok() ? manager->Load(record) : record.damage;
    if (absl::IsDataLoss(session.status())) {
      absl::MutexLock lock(&manager->mu_);
      manager->quarantined_[record.name] = {record.id, record.name, session.status()};
      continue;
    }
    if (!session.ok()) return session.status();
    absl::MutexLock lock(&manager->mu_);
    manager->Register(*std::move(session));
  }
  manager->checkpointer_ = std::thread([m = manager.get()] { m->CheckpointLoop(); });
  return manager;
}

SessionManager::SessionManager(Store* store, const SessionManagerOptions& options)
    : store_(store), options_(options) {}

SessionManager::~SessionManager() {
  {
    absl::MutexLock lock(&stop_mu_);
    stop_ = true;
  }
  if (checkpointer_.joinable()) checkpointer_.join();
}

absl::StatusOr<std::unique_ptr<Session>> SessionManager::Load(const SessionRecord& record) {
  absl::StatusOr<CheckpointRecord> checkpoint = store_->GetCheckpoint(record.id);
  if (absl::IsNotFound(checkpoint.status())) checkpoint = CheckpointRecord();
  if (!checkpoint.ok()) return checkpoint.status();
  absl::StatusOr<LogStart> start = store_->GetLogStart(record.id);
  if (!start.ok()) return start.status();
  absl::StatusOr<std::unique_ptr<Session>> session = Build(
      record, [&](const auto& fn) { return store_->ReadLog(record.id, 0, fn); },
      checkpoint->agent_state, *start);
  if (!session.ok()) {
    return absl::Status(session.status().code(),
                        absl::StrCat("loading session '", record.name, "' (id ", record.id,
                                     "): ", session.status().message()));
  }
  (*session)->RestoreCounters(checkpoint->steps, checkpoint->episodes, checkpoint->ingested);
  (*session)->set_last_checkpoint(checkpoint->created_unix_micros);
  if (absl::Status s = SetWatermarks(**session); !s.ok()) return s;
  return session;
}

absl::Status SessionManager::SetWatermarks(Session& session) {
  absl::StatusOr<ClientWatermarks> marks = store_->Watermarks(session.id());
  if (!marks.ok()) return marks.status();
  for (const auto& [client, seq] : *marks) session.SetWatermark(client, seq);
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Session>> SessionManager::Build(
    const SessionRecord& record,
    const std::function<
        absl::Status(const std::function<absl::Status(int64_t, const Transition&)>&)>& read_log,
    absl::string_view agent_state, const LogStart& start) {
  // The weights, the memory and its trees are allocated here, all before the session is
  // shared or stored: an allocation that fails leaves nothing behind.
  try {
    absl::StatusOr<std::unique_ptr<Session>> session = Session::Create(record, store_);
    if (!session.ok()) return session.status();
    absl::StatusOr<int64_t> end = (*session)->Replay(read_log, start);
    if (!end.ok()) return end.status();
    if (absl::Status s = (*session)->RestoreAgent(agent_state); !s.ok()) {
      return WithField(absl::DataLossError(absl::StrCat("agent_state is damaged: ", s.message())),
                       "agent_state");
    }
    (*session)->SetLogSize(*end);
    return session;
  } catch (const std::bad_alloc&) {
    return WithField(WithReason(absl::ResourceExhaustedError(absl::StrCat(
                                    "options: the memory of session '", record.name,
                                    "' could not be allocated: ask for fewer weights or a "
                                    "smaller capacity")),
                                reason::kOutOfMemory),
                     "options");
  }
}

void SessionManager::Register(std::shared_ptr<Session> session) {
  session->CountInto(registered_bytes_);
  by_name_[session->name()] = session->id();
  std::shared_ptr<Session>& slot = by_id_[session->id()];
  if (slot != nullptr) slot->CountInto(nullptr);  // reloaded: the old one is gone
  slot = std::move(session);
  RecountLocked();
}

void SessionManager::UnregisterLocked(int64_t id) {
  const auto it = by_id_.find(id);
  if (it == by_id_.end()) return;
  it->second->CountInto(nullptr);
  by_name_.erase(it->second->name());
  by_id_.erase(it);
  RecountLocked();
}

uint64_t SessionManager::EstimatedBytes() const { return registered_bytes_->load(); }

namespace {

absl::Status OverBudget(uint64_t estimate, uint64_t budget, absl::string_view what) {
  return WithReason(absl::ResourceExhaustedError(absl::StrCat(
                        what, ": the sessions would hold an estimated ", estimate,
                        " bytes, past the daemon's memory budget of ", budget,
                        " (--memory_budget_bytes): delete sessions, or give them a capacity")),
                    reason::kMemoryBudgetExceeded);
}

}  // namespace

void SessionManager::RecountLocked() {
  uint64_t bytes = 0;
  uint64_t largest_weights = 0;
  for (const auto& [id, session] : by_id_) {
    largest_weights = std::max(largest_weights, session->weight_bytes());
  }
  for (const auto& [name, in_flight] : reserved_) {
    bytes += in_flight.bytes;
    largest_weights = std::max(largest_weights, in_flight.weight_bytes);
  }
  pending_bytes_ = bytes + largest_weights;
}

void SessionManager::AddReservedLocked(std::string name, InFlight in_flight) {
  reserved_[std::move(name)] = std::move(in_flight);
  RecountLocked();
}

void SessionManager::EraseReservedLocked(absl::string_view name) {
  reserved_.erase(name);
  RecountLocked();
}

absl::Status SessionManager::CheckMemoryBudget(const Session& session) const {
  if (options_.memory_budget_bytes == 0 || session.memory_full()) return absl::OkStatus();
  // Without the lock, whatever the number of sessions: every step of every session asks.
  const uint64_t estimate = CommittedBytes();
  if (estimate < options_.memory_budget_bytes) return absl::OkStatus();
  return OverBudget(estimate, options_.memory_budget_bytes,
                    absl::StrCat("session '", session.name(), "' learns no more"));
}

absl::StatusOr<SessionManager::Reserved> SessionManager::ReserveReplace(
    absl::string_view name, absl::string_view request_id, uint64_t planned, uint64_t weight_bytes,
    uint64_t replaced) {
  if (!request_id.empty()) {
    if (absl::Status s = CheckName(request_id, "request_id"); !s.ok()) return s;
  }
  absl::MutexLock lock(&mu_);
  absl::StatusOr<std::shared_ptr<Session>> retried = RetriedLocked(request_id, name, "request_id");
  if (!retried.ok()) return retried.status();
  if (*retried != nullptr) return Reserved{nullptr, *std::move(retried)};
  // Restores are serialized (admin_mu_), and a create or import never reserves a taken name.
  assert(!reserved_.contains(name));
  // Counted as what it adds to the old session until it replaces it.
  AddReservedLocked(std::string(name),
                    {std::string(request_id), planned - std::min(planned, replaced), weight_bytes,
                     /*replaces=*/true});
  if (const uint64_t estimate = CommittedBytes();
      options_.memory_budget_bytes != 0 && estimate > options_.memory_budget_bytes) {
    EraseReservedLocked(name);
    return OverBudget(estimate, options_.memory_budget_bytes,
                      absl::StrCat("session '", name, "' is not replaced"));
  }
  return Reserved{std::unique_ptr<Reservation>(new Reservation(this, std::string(name))), nullptr};
}

absl::Status SessionManager::CheckImportFits(absl::string_view name, absl::string_view options,
                                             uint64_t rows) const {
  if (options_.memory_budget_bytes == 0) return absl::OkStatus();
  absl::StatusOr<uint64_t> planned = Session::PlannedBytes(options, rows);
  if (!planned.ok()) return InField("header", planned.status());
  const uint64_t estimate = CommittedBytes() + *planned;
  if (estimate <= options_.memory_budget_bytes) return absl::OkStatus();
  return OverBudget(estimate, options_.memory_budget_bytes,
                    absl::StrCat("session '", name, "' is not imported"));
}

absl::StatusOr<SessionManager::Reserved> SessionManager::Reserve(const Claim& claim) {
  if (!claim.request_id.empty()) {
    if (absl::Status s = CheckName(claim.request_id, claim.request_field); !s.ok()) return s;
  }
  absl::MutexLock lock(&mu_);
  absl::StatusOr<std::shared_ptr<Session>> retried =
      RetriedLocked(claim.request_id, claim.name, claim.request_field);
  if (!retried.ok()) return retried.status();
  if (*retried != nullptr) return Reserved{nullptr, *std::move(retried)};
  const std::string& name = claim.name;
  if (by_name_.contains(name) || reserved_.contains(name) || quarantined_.contains(name)) {
    return WithReason(
        absl::AlreadyExistsError(absl::StrCat(claim.field, ": session '", name, "' exists")),
        reason::kSessionExists);
  }
  const auto making = std::count_if(reserved_.begin(), reserved_.end(),
                                    [](const auto& r) { return !r.second.replaces; });
  if (by_id_.size() + quarantined_.size() + static_cast<size_t>(making) >=
      static_cast<size_t>(options_.max_sessions)) {
    return WithReason(absl::ResourceExhaustedError(absl::StrCat("the daemon holds its maximum of ",
                                                                options_.max_sessions,
                                                                " sessions (--max_sessions)")),
                      reason::kQuotaExceeded);
  }
  AddReservedLocked(name, {claim.request_id, claim.bytes, claim.weight_bytes});
  if (const uint64_t estimate = CommittedBytes();
      options_.memory_budget_bytes != 0 && estimate > options_.memory_budget_bytes) {
    EraseReservedLocked(name);
    return OverBudget(estimate, options_.memory_budget_bytes,
                      absl::StrCat("session '", name, "' is not made"));
  }
  return Reserved{std::unique_ptr<Reservation>(new Reservation(this, name)), nullptr};
}

void SessionManager::Reservation::Commit(std::shared_ptr<Session> session) {
  absl::MutexLock lock(&manager_->mu_);
  // Counted before its reservation goes: a budget check meanwhile sees too much, never too little.
  manager_->Register(std::move(session));
  manager_->EraseReservedLocked(name_);
  manager_->quarantined_.erase(name_);  // a restore over a quarantined session serves it again
  committed_ = true;
}

SessionManager::Reservation::~Reservation() {
  if (committed_) return;
  absl::MutexLock lock(&manager_->mu_);
  manager_->EraseReservedLocked(name_);
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Retried(absl::string_view request_id,
                                                                 absl::string_view name,
                                                                 absl::string_view field) const {
  if (request_id.empty()) return nullptr;
  if (absl::Status s = CheckName(request_id, field); !s.ok()) return s;
  absl::MutexLock lock(&mu_);
  return RetriedLocked(request_id, name, field);
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::RetriedLocked(
    absl::string_view request_id, absl::string_view name, absl::string_view field) const {
  if (request_id.empty()) return nullptr;
  const auto reused = [&](absl::string_view other) {
    return WithReason(
        InvalidField(field, absl::StrCat("'", request_id, "' was used for session '", other, "'")),
        reason::kRequestIdReused);
  };
  for (const auto& [id, session] : by_id_) {
    if (session->request_id() != request_id) continue;
    if (session->name() == name) return session;
    return reused(session->name());
  }
  for (const auto& [reserved, in_flight] : reserved_) {
    if (in_flight.request_id != request_id) continue;
    if (reserved != name) return reused(reserved);
    // The first call's answer is not known yet; its retry asks again once it is.
    return WithRetryDelay(
        WithReason(absl::AbortedError(absl::StrCat(field, ": the call with '", request_id,
                                                   "' making session '", name,
                                                   "' is still running; retry it for its answer")),
                   reason::kRequestInProgress),
        absl::Milliseconds(100));
  }
  return nullptr;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Create(const NewSession& request) {
  if (absl::Status s = CheckName(request.name, "name"); !s.ok()) return s;
  // Check the options before anything is reserved or stored, and store them with every default
  // chosen written out, so that GetSession shows what runs.
  absl::StatusOr<ChosenOptions> chosen = ChooseNewOptions(request.options, options_.capacity);
  if (!chosen.ok()) return chosen.status();
  if (absl::Status s = CheckPlanningTime(chosen->config, options_.max_planning_time,
                                         "options.agent.planning.time_us");
      !s.ok()) {
    return s;
  }
  absl::StatusOr<uint64_t> planned = Session::PlannedBytes(chosen->bytes, /*samples=*/0);
  if (!planned.ok()) return planned.status();
  absl::StatusOr<uint64_t> weights = Session::PlannedWeightBytes(chosen->bytes);
  if (!weights.ok()) return weights.status();
  absl::StatusOr<Reserved> reserved =
      Reserve({request.name, "name", request.request_id, "request_id", *planned, *weights});
  if (!reserved.ok()) return reserved.status();
  if (reserved->retried != nullptr) return reserved->retried;
  // Built before its row is written, so that a session that cannot be built leaves no row.
  SessionRecord probe;
  probe.name = request.name;
  probe.options = chosen->bytes;
  absl::StatusOr<std::unique_ptr<Session>> session = Build(
      probe, [](const auto&) { return absl::OkStatus(); }, /*agent_state=*/"");
  if (!session.ok()) return session.status();
  absl::StatusOr<SessionRecord> record =
      store_->CreateSession(request.name, chosen->bytes, request.request_id);
  if (!record.ok()) return record.status();
  (*session)->Adopt(*record);
  std::shared_ptr<Session> shared = *std::move(session);
  LogSession(ops::LogLevel::kInfo, "session_created", *shared);
  reserved->reservation->Commit(shared);
  return shared;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Find(const SessionRef& ref,
                                                              absl::string_view field) const {
  absl::MutexLock lock(&mu_);
  if (std::optional<QuarantinedSession> q = FindQuarantined(ref); q.has_value()) {
    return QuarantineError(*q, field);
  }
  switch (ref.by) {
    case SessionRef::By::kName: {
      auto it = by_name_.find(ref.name);
      if (it == by_name_.end()) {
        // A name no session could have is the caller's mistake, not a missing session.
        if (absl::Status s = CheckName(ref.name, absl::StrCat(field, ".name")); !s.ok()) return s;
        return WithReason(
            absl::NotFoundError(absl::StrCat(field, ": no session named '", ref.name, "'")),
            reason::kSessionNotFound);
      }
      return by_id_.at(it->second);
    }
    case SessionRef::By::kId: {
      auto it = by_id_.find(static_cast<int64_t>(ref.id));
      if (it == by_id_.end()) {
        return WithReason(absl::NotFoundError(absl::StrCat(field, ": no session with id ", ref.id)),
                          reason::kSessionNotFound);
      }
      return it->second;
    }
    case SessionRef::By::kNothing:
      break;
  }
  return absl::InvalidArgumentError(absl::StrCat(field, " must give a session name or id"));
}

std::optional<QuarantinedSession> SessionManager::FindQuarantined(const SessionRef& ref) const {
  if (ref.by == SessionRef::By::kName) {
    const auto it = quarantined_.find(ref.name);
    if (it != quarantined_.end()) return it->second;
  } else if (ref.by == SessionRef::By::kId) {
    for (const auto& [name, q] : quarantined_) {
      if (q.id == static_cast<int64_t>(ref.id)) return q;
    }
  }
  return std::nullopt;
}

std::vector<QuarantinedSession> SessionManager::Quarantined() const {
  absl::MutexLock lock(&mu_);
  std::vector<QuarantinedSession> sessions;
  for (const auto& [name, q] : quarantined_) sessions.push_back(q);
  std::sort(sessions.begin(), sessions.end(),
            [](const auto& a, const auto& b) { return a.name < b.name; });
  return sessions;
}

std::vector<std::shared_ptr<Session>> SessionManager::List() const {
  absl::MutexLock lock(&mu_);
  std::vector<std::shared_ptr<Session>> sessions;
  for (const auto& [id, session] : by_id_) sessions.push_back(session);
  std::sort(sessions.begin(), sessions.end(),
            [](const auto& a, const auto& b) { return a->name() < b->name(); });
  return sessions;
}

absl::Status SessionManager::Delete(const SessionRef& ref) {
  absl::MutexLock admin(&admin_mu_);
  std::optional<QuarantinedSession> quarantined;
  {
    absl::MutexLock lock(&mu_);
    quarantined = FindQuarantined(ref);
  }
  if (quarantined.has_value()) {
    if (absl::Status s = store_->DeleteSession(quarantined->id); !s.ok()) return s;
    absl::MutexLock lock(&mu_);
    quarantined_.erase(quarantined->name);
    return absl::OkStatus();
  }
  absl::StatusOr<std::shared_ptr<Session>> session = Find(ref);
  if (!session.ok()) return session.status();
  // Closed first, so that nothing of it is appended after the store's drain; forgotten only once
  // the store has deleted it. A delete that fails leaves it closed but listed, as it still is in
  // the store (a restart loads it again), so that the delete can be retried.
  (*session)->Close();
  if (absl::Status s = store_->DeleteSession((*session)->id()); !s.ok()) return s;
  absl::MutexLock lock(&mu_);
  UnregisterLocked((*session)->id());
  LogSession(ops::LogLevel::kInfo, "session_deleted", **session);
  return absl::OkStatus();
}

absl::StatusOr<SessionManager::Repaired> SessionManager::Repair(const SessionRef& ref) {
  absl::MutexLock admin(&admin_mu_);
  std::optional<QuarantinedSession> quarantined;
  {
    absl::MutexLock lock(&mu_);
    quarantined = FindQuarantined(ref);
  }
  if (!quarantined.has_value()) {
    absl::StatusOr<std::shared_ptr<Session>> session = Find(ref);
    if (!session.ok()) return session.status();
    return absl::FailedPreconditionError(absl::StrCat(
        "session: '", (*session)->name(), "' is not quarantined: there is nothing to repair"));
  }
  Repaired repaired;
  repaired.finding = std::string(quarantined->finding.message());
  absl::StatusOr<RepairReport> report = store_->RepairSession(quarantined->id);
  if (!report.ok()) return Prefixed("session: ", report.status());
  repaired.report = *report;
  absl::StatusOr<SessionRecord> record = store_->GetSession(quarantined->id);
  if (!record.ok()) return record.status();
  absl::StatusOr<std::unique_ptr<Session>> session = Load(*record);
  if (!session.ok()) {
    absl::MutexLock lock(&mu_);
    quarantined_[quarantined->name].finding = session.status();
    return session.status();
  }
  repaired.session = *std::move(session);
  absl::MutexLock lock(&mu_);
  quarantined_.erase(quarantined->name);
  Register(repaired.session);
  return repaired;
}

absl::StatusOr<std::vector<Finding>> SessionManager::CheckStore() {
  // The sessions as they were when the check began: one replaced or repaired meanwhile (a new
  // Session object under the same id) is not the content the check read.
  absl::flat_hash_map<int64_t, std::shared_ptr<Session>> checked;
  for (std::shared_ptr<Session>& session : List()) checked[session->id()] = std::move(session);
  absl::StatusOr<std::vector<Finding>> findings = store_->Check();
  if (!findings.ok()) return findings.status();
  // The first finding of each session names its quarantine.
  std::map<int64_t, const Finding*> named;
  for (const Finding& f : *findings) {
    if (f.session != 0) named.try_emplace(f.session, &f);
  }
  uint64_t quarantined = 0;
  {
    // Serialized with restores, deletes and checkpoints, which replace or drop sessions.
    absl::MutexLock admin(&admin_mu_);
    for (const auto& [id, finding] : named) {
      std::shared_ptr<Session> session;
      {
        absl::MutexLock lock(&mu_);
        const auto it = by_id_.find(id);
        const auto before = checked.find(id);
        // Quarantined already, gone, or not the session the check read.
        if (it == by_id_.end() || before == checked.end() || before->second != it->second) {
          continue;
        }
        session = it->second;
      }
      const QuarantinedSession q{id, session->name(), absl::DataLossError(ToString(*finding))};
      // Quiet while it closes: no call of it runs on, and every later one answers DATA_LOSS.
      if (!session->CloseReplacing([] { return absl::OkStatus(); }, QuarantineError(q, "session"))
               .ok()) {
        continue;  // closed meanwhile (deleted or replaced)
      }
      LogSession(ops::LogLevel::kError, "session_quarantined", *session,
                 {{"finding", ToString(*finding)}});
      absl::MutexLock lock(&mu_);
      UnregisterLocked(id);
      quarantined_[q.name] = q;
      ++quarantined;
    }
  }
  absl::MutexLock lock(&mu_);
  ++check_counters_.checks;
  check_counters_.findings += findings->size();
  check_counters_.quarantined += quarantined;
  return findings;
}

SessionManager::CheckCounters SessionManager::check_counters() const {
  absl::MutexLock lock(&mu_);
  return check_counters_;
}

absl::Status SessionManager::Checkpoint(Session& session) {
  // The cut and its put in one piece: a restore between them would be overwritten by the agent
  // it replaced, and of two checkpoints of a session the later cut must land last.
  absl::MutexLock admin(&admin_mu_);
  const absl::Time start = absl::Now();
  absl::StatusOr<Session::Cut> cut = session.TakeCut(/*for_checkpoint=*/true);
  if (!cut.ok()) return absl::IsNotFound(cut.status()) ? absl::OkStatus() : cut.status();
  CheckpointRecord record;
  record.agent_state = std::move(cut->agent_state);
  record.log_size = cut->log_size;
  record.created_unix_micros = absl::ToUnixMicros(absl::Now());
  record.steps = cut->steps;
  record.episodes = cut->episodes;
  record.ingested = cut->ingested;
  // No compaction while an export reads the log (it would lose the rows it has yet to read).
  bool exported;
  {
    absl::MutexLock lock(&mu_);
    exported = exports_.contains(session.id());
  }
  const LogStart* trim = cut->trim.has_value() && !exported ? &*cut->trim : nullptr;
  if (absl::Status s = store_->PutCheckpoint(session.id(), record, trim);
      !s.ok() && !absl::IsNotFound(s)) {
    session.set_dirty();  // retried at the next round, even if the agent learns nothing more
    return s;
  }
  session.set_last_checkpoint(record.created_unix_micros);
  checkpoint_seconds_.Observe(absl::ToDoubleSeconds(absl::Now() - start));
  return absl::OkStatus();
}

absl::Status SessionManager::CheckpointAll() {
  absl::Status first;
  for (const std::shared_ptr<Session>& session : List()) {
    if (!session->dirty()) continue;
    absl::Status s = Checkpoint(*session);
    if (s.ok()) continue;
    LogSession(ops::LogLevel::kWarning, "checkpoint_failed", *session,
               {{"cause", ops::StatusField(s)}});
    if (first.ok()) first = s;
  }
  return first;
}

absl::Status SessionManager::ReloadStopped() {
  std::vector<std::shared_ptr<Session>> stopped = List();
  stopped.erase(std::remove_if(stopped.begin(), stopped.end(),
                               [](const auto& s) { return s->store_fault().ok(); }),
                stopped.end());
  if (stopped.empty()) return absl::OkStatus();  // the common case: no lock taken
  absl::MutexLock admin(&admin_mu_);
  absl::Status first;
  for (const std::shared_ptr<Session>& old : stopped) {
    if (old->closed()) continue;  // deleted or replaced meanwhile
    // A stopped session's cause, then each new cause that keeps it stopped, is logged once:
    // the poll repeats every second while the disk stays full.
    const auto failed = [&](absl::Status s) {
      admin_mu_.AssertHeld();  // called below, under admin (for -Wthread-safety)
      std::string& reported = stop_reported_[old->id()];
      if (reported.empty()) {
        reported = ops::StatusField(old->store_fault());
        LogSession(ops::LogLevel::kError, "session_stopped", *old, {{"cause", reported}});
      }
      if (const std::string cause = ops::StatusField(s); cause != reported) {
        reported = cause;
        LogSession(ops::LogLevel::kWarning, "reload_failed", *old, {{"cause", cause}});
      }
      if (first.ok()) first = std::move(s);
    };
    // Not while the disk is still full: the reloaded session would fail at its first append.
    if (absl::Status s = store_->ProbeWrite(); !s.ok()) {
      failed(s);
      continue;
    }
    absl::StatusOr<SessionRecord> record = store_->GetSession(old->id());
    if (!record.ok()) {
      failed(record.status());
      continue;
    }
    absl::StatusOr<std::unique_ptr<Session>> session = Load(*record);
    if (!session.ok()) {
      failed(session.status());
      continue;
    }
    // The log read above is the whole of it: the store refuses the old session's appends, and
    // once its queued ones are drained (refused too) the new session's may commit. It is
    // registered before the old one answers ABORTED, so that a client reconnecting at once
    // finds it.
    std::shared_ptr<Session> reloaded = *std::move(session);
    const absl::Status closed = old->CloseReplacing(
        [&] {
          store_->Flush().IgnoreError();  // each failure went to its append's callback
          store_->AcceptAppends(old->id());
          absl::MutexLock lock(&mu_);
          Register(reloaded);
          return absl::OkStatus();
        },
        WithReason(absl::AbortedError(absl::StrCat(
                       "session '", old->name(),
                       "' was reloaded from the store after an append failed to commit: "
                       "reconnect and resend from the durable step")),
                   reason::kSessionReloaded));
    if (!closed.ok()) {
      failed(closed);
      continue;
    }
    stop_reported_.erase(old->id());
    LogSession(ops::LogLevel::kInfo, "session_reloaded", *reloaded);
  }
  return first;
}

absl::StatusOr<size_t> SessionManager::ExpireClients() {
  if (options_.client_ttl == absl::InfiniteDuration()) return 0;
  const absl::Time seen_before = absl::Now() - options_.client_ttl;
  // Serialized with restores and deletes, which replace or drop the watermark rows.
  absl::MutexLock admin(&admin_mu_);
  size_t expired = 0;
  absl::Status first;
  for (const std::shared_ptr<Session>& session : List()) {
    absl::StatusOr<size_t> n =
        session->ExpireClients(seen_before, [&](const std::vector<std::string>& keys) {
          return store_->DeleteWatermarks(session->id(), keys);
        });
    if (n.ok()) {
      expired += *n;
    } else if (first.ok() && !session->closed()) {
      first = n.status();
    }
  }
  if (!first.ok()) return first;
  return expired;
}

void SessionManager::CheckpointLoop() {
  constexpr absl::Duration kReloadPoll = absl::Seconds(1);
  absl::MutexLock lock(&stop_mu_);
  absl::Time next_checkpoint = absl::Now() + options_.checkpoint_interval;
  while (!stop_) {
    stop_mu_.AwaitWithTimeout(absl::Condition(&stop_),
                              std::min(kReloadPoll, next_checkpoint - absl::Now()));
    if (stop_) break;
    stop_mu_.Unlock();
    // A failed reload is tried again at the next poll, a failed checkpoint at the next interval
    // (the previous checkpoint stays valid).
    ReloadStopped().IgnoreError();
    ExpireClients().IgnoreError();  // tried again at the next poll
    if (absl::Now() >= next_checkpoint) {
      CheckpointAll().IgnoreError();
      next_checkpoint = absl::Now() + options_.checkpoint_interval;
    }
    stop_mu_.Lock();
  }
}

absl::StatusOr<SnapshotInfo> SessionManager::CreateSnapshot(const NewSnapshot& request) {
  if (absl::Status s = CheckName(request.name, "name"); !s.ok()) return s;
  absl::MutexLock admin(&admin_mu_);
  absl::StatusOr<std::shared_ptr<Session>> session = Find(request.session);
  if (!session.ok()) return session.status();
  if (!request.request_id.empty()) {
    if (absl::Status s = CheckName(request.request_id, "request_id"); !s.ok()) return s;
    absl::StatusOr<std::vector<SnapshotRecord>> snapshots = store_->ListSnapshots();
    if (!snapshots.ok()) return snapshots.status();
    for (const SnapshotRecord& r : *snapshots) {
      if (r.request_id != request.request_id) continue;
      // A retry answers what the first call made; the same id on another session's snapshot
      // is a reuse (and names no snapshot the caller may not see).
      if (r.session_name != (*session)->name()) {
        return WithReason(InvalidField("request_id", absl::StrCat("'", r.request_id,
                                                                  "' was used for a snapshot of "
                                                                  "another session")),
                          reason::kRequestIdReused);
      }
      if (r.name == request.name) return InfoOf(r);
      return WithReason(
          InvalidField("request_id",
                       absl::StrCat("'", r.request_id, "' was used for snapshot '", r.name, "'")),
          reason::kRequestIdReused);
    }
  }
  absl::StatusOr<Session::Cut> cut = (*session)->TakeCut(/*for_checkpoint=*/false);
  if (!cut.ok()) return cut.status();
  absl::StatusOr<SnapshotRecord> record = store_->CreateSnapshot(
      request.name, (*session)->id(), (*session)->options(), cut->agent_state, cut->log_size,
      cut->watermarks, request.request_id, {cut->steps, cut->episodes, cut->ingested});
  if (absl::IsAlreadyExists(record.status())) {
    return WithReason(absl::AlreadyExistsError(absl::StrCat("name: ", record.status().message())),
                      reason::kSnapshotExists);
  }
  if (!record.ok()) return record.status();
  return InfoOf(*record);
}

absl::StatusOr<std::vector<SnapshotInfo>> SessionManager::ListSnapshots() {
  absl::StatusOr<std::vector<SnapshotRecord>> records = store_->ListSnapshots();
  if (!records.ok()) return records.status();
  std::vector<SnapshotInfo> snapshots;
  for (const SnapshotRecord& r : *records) snapshots.push_back(InfoOf(r));
  return snapshots;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::RestoreSnapshot(
    const SnapshotRestore& request) {
  if (request.snapshot.empty()) return InvalidField("snapshot", "must be given");
  absl::MutexLock admin(&admin_mu_);
  absl::StatusOr<SnapshotRecord> snapshot = store_->GetSnapshot(request.snapshot);
  if (!snapshot.ok()) return SnapshotError(snapshot.status());
  absl::StatusOr<LogStart> start = store_->GetSnapshotLogStart(request.snapshot);
  if (!start.ok()) return SnapshotError(start.status());
  switch (request.target) {
    case SnapshotRestore::Target::kNewSession:
      return RestoreIntoNew(request, *snapshot, *start);
    case SnapshotRestore::Target::kReplace: {
      std::optional<QuarantinedSession> quarantined;
      {
        absl::MutexLock lock(&mu_);
        quarantined = FindQuarantined(request.replace);
      }
      if (quarantined.has_value()) {
        return ReplaceQuarantined(*quarantined, request, *snapshot, *start);
      }
      return ReplaceServed(request, *snapshot, *start);
    }
    case SnapshotRestore::Target::kNothing:
      break;
  }
  return absl::InvalidArgumentError("target: give new_session or replace");
}

absl::StatusOr<std::unique_ptr<Session>> SessionManager::BuildFromSnapshot(
    const SessionRecord& record, SnapshotRecord& snapshot, const LogStart& start) {
  absl::StatusOr<std::unique_ptr<Session>> session = Build(
      record, [&](const auto& fn) { return store_->ReadSnapshotLog(snapshot.name, fn); },
      snapshot.agent_state, start);
  // The agent holds it now: no second copy lives on through the store's restore.
  std::string().swap(snapshot.agent_state);
  if (!session.ok()) return session;
  const SessionCounters& c = snapshot.counters;
  (*session)->RestoreCounters(c.steps, c.episodes, c.ingested);
  return session;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::RestoreIntoNew(
    const SnapshotRestore& request, SnapshotRecord& snapshot, const LogStart& start) {
  if (absl::Status s = CheckName(request.new_session, "new_session"); !s.ok()) return s;
  absl::StatusOr<uint64_t> planned =
      Session::PlannedBytes(snapshot.options, static_cast<uint64_t>(snapshot.log_size));
  if (!planned.ok()) return SnapshotUnusable(request.snapshot, planned.status());
  absl::StatusOr<uint64_t> weights = Session::PlannedWeightBytes(snapshot.options);
  if (!weights.ok()) return SnapshotUnusable(request.snapshot, weights.status());
  absl::StatusOr<Reserved> reserved = Reserve(
      {request.new_session, "new_session", request.request_id, "request_id", *planned, *weights});
  if (!reserved.ok()) return reserved.status();
  if (reserved->retried != nullptr) return reserved->retried;
  // Read and check the snapshot completely before anything is stored; the session built then
  // takes the record the store gives it.
  SessionRecord probe;
  probe.name = request.new_session;
  probe.options = snapshot.options;
  absl::StatusOr<std::unique_ptr<Session>> session = BuildFromSnapshot(probe, snapshot, start);
  if (!session.ok()) return SnapshotUnusable(request.snapshot, session.status());
  absl::StatusOr<SessionRecord> record =
      store_->CreateSessionFromSnapshot(request.snapshot, request.new_session, request.request_id);
  if (!record.ok()) return record.status();
  (*session)->Adopt(*record);
  if (absl::Status s = SetWatermarks(**session); !s.ok()) return s;
  std::shared_ptr<Session> shared = *std::move(session);
  LogSession(ops::LogLevel::kInfo, "session_restored", *shared, {{"snapshot", request.snapshot}});
  reserved->reservation->Commit(shared);
  return shared;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::ReplaceServed(
    const SnapshotRestore& request, SnapshotRecord& snapshot, const LogStart& start) {
  absl::StatusOr<std::shared_ptr<Session>> old = Find(request.replace, "replace");
  if (!old.ok()) return old.status();
  absl::StatusOr<uint64_t> planned =
      Session::PlannedBytes(snapshot.options, static_cast<uint64_t>(snapshot.log_size));
  if (!planned.ok()) return SnapshotUnusable(request.snapshot, planned.status());
  absl::StatusOr<uint64_t> weights = Session::PlannedWeightBytes(snapshot.options);
  if (!weights.ok()) return SnapshotUnusable(request.snapshot, weights.status());
  absl::StatusOr<Reserved> reserved = ReserveReplace((*old)->name(), request.request_id, *planned,
                                                     *weights, (*old)->estimated_bytes());
  if (!reserved.ok()) return reserved.status();
  if (reserved->retried != nullptr) return reserved->retried;
  SessionRecord record;
  record.id = (*old)->id();
  record.name = (*old)->name();
  record.options = snapshot.options;
  record.created_unix_micros = (*old)->created_unix_micros();
  record.request_id = request.request_id;
  absl::StatusOr<std::unique_ptr<Session>> session = BuildFromSnapshot(record, snapshot, start);
  if (absl::IsResourceExhausted(session.status())) return session.status();
  if (!session.ok()) {
    return absl::DataLossError(absl::StrCat("snapshot '", request.snapshot,
                                            "' is unusable (session '", record.name,
                                            "' left unchanged): ", session.status().message()));
  }
  // With the old session quiet from before the store's drain until it is closed: a step it
  // stored in between would land in the restored log but not in the new session.
  if (absl::Status s = (*old)->CloseReplacing([&] {
        return store_->ReplaceSessionFromSnapshot(request.snapshot, record.id, request.request_id)
            .status();
      });
      !s.ok()) {
    return s;
  }
  if (absl::Status s = SetWatermarks(**session); !s.ok()) return s;
  std::shared_ptr<Session> shared = *std::move(session);
  LogSession(ops::LogLevel::kInfo, "session_restored", *shared, {{"snapshot", request.snapshot}});
  reserved->reservation->Commit(shared);
  return shared;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::ReplaceQuarantined(
    const QuarantinedSession& quarantined, const SnapshotRestore& request, SnapshotRecord& snapshot,
    const LogStart& start) {
  SessionRecord record;
  record.id = quarantined.id;
  record.name = quarantined.name;
  record.request_id = request.request_id;
  record.options = snapshot.options;
  absl::StatusOr<uint64_t> planned =
      Session::PlannedBytes(snapshot.options, static_cast<uint64_t>(snapshot.log_size));
  if (!planned.ok()) return SnapshotUnusable(request.snapshot, planned.status());
  absl::StatusOr<uint64_t> weights = Session::PlannedWeightBytes(snapshot.options);
  if (!weights.ok()) return SnapshotUnusable(request.snapshot, weights.status());
  // A quarantined session holds no memory.
  absl::StatusOr<Reserved> reserved =
      ReserveReplace(record.name, request.request_id, *planned, *weights, /*replaced=*/0);
  if (!reserved.ok()) return reserved.status();
  if (reserved->retried != nullptr) return reserved->retried;
  absl::StatusOr<std::unique_ptr<Session>> session = BuildFromSnapshot(record, snapshot, start);
  if (!session.ok()) {
    return absl::DataLossError(absl::StrCat("snapshot '", request.snapshot,
                                            "' is unusable (session '", record.name,
                                            "' left quarantined): ", session.status().message()));
  }
  absl::StatusOr<SessionRecord> stored =
      store_->ReplaceSessionFromSnapshot(request.snapshot, record.id, request.request_id);
  if (!stored.ok()) return stored.status();
  (*session)->Adopt(*stored);
  if (absl::Status s = SetWatermarks(**session); !s.ok()) return s;
  std::shared_ptr<Session> shared = *std::move(session);
  reserved->reservation->Commit(shared);  // and out of quarantine
  return shared;
}

absl::Status SessionManager::DeleteSnapshot(absl::string_view snapshot) {
  if (snapshot.empty()) return InvalidField("snapshot", "must be given");
  absl::MutexLock admin(&admin_mu_);
  return SnapshotError(store_->DeleteSnapshot(snapshot));
}

absl::StatusOr<std::unique_ptr<SessionManager::ExportCursor>> SessionManager::BeginExport(
    const SessionRef& ref) {
  absl::StatusOr<std::shared_ptr<Session>> session = Find(ref);
  if (!session.ok()) return session.status();
  absl::StatusOr<Session::Cut> cut = (*session)->TakeCut(/*for_checkpoint=*/false);
  if (!cut.ok()) return cut.status();
  if (absl::Status s = store_->Flush(); !s.ok()) return s;
  // Pinned, and its start read, between two checkpoints (which hold admin_mu_): no compaction
  // moves the start from here on.
  absl::MutexLock admin(&admin_mu_);
  std::unique_ptr<ExportCursor> cursor(new ExportCursor(this, *session));
  absl::StatusOr<LogStart> start = store_->GetLogStart((*session)->id());
  if (!start.ok()) return start.status();
  cursor->next_ = start->index;
  SessionHeader& header = cursor->header_;
  header.format_version = kExportFormatVersion;
  header.name = (*session)->name();
  header.options = (*session)->options();
  // A compacted log exports the rows it holds, numbered from 0 by the import.
  header.logged_transitions = static_cast<uint64_t>(cut->log_size - start->index);
  header.clients = MarksOf(cut->watermarks);
  header.compacted_repeats = static_cast<uint64_t>(start->repeats);
  header.compacted_reward_min = start->reward_min;
  header.compacted_reward_max = start->reward_max;
  for (const int64_t index : start->repeated) {
    if (index < cut->log_size) header.repeated_transitions.push_back(index - start->index);
  }
  cursor->agent_state_ = std::move(cut->agent_state);
  cursor->end_ = cut->log_size;
  return cursor;
}

SessionManager::ExportCursor::ExportCursor(SessionManager* manager,
                                           std::shared_ptr<Session> session)
    : manager_(manager), store_(manager->store_), session_(std::move(session)) {
  absl::MutexLock lock(&manager_->mu_);
  ++manager_->exports_[session_->id()];
}

SessionManager::ExportCursor::~ExportCursor() {
  absl::MutexLock lock(&manager_->mu_);
  const auto it = manager_->exports_.find(session_->id());
  if (--it->second == 0) manager_->exports_.erase(it);
}

absl::Status SessionManager::ExportCursor::CheckOpen() const {
  // Not under admin_mu_ (a slow reader would hold up every checkpoint): a restore or delete
  // that came after the cut gives another log than the header's agent learned from. A restore
  // replaces the log and closes the session under the session's lock, which closed() takes,
  // so a batch read before closed() answers false is of the cut's log.
  if (!session_->closed()) return absl::OkStatus();
  return WithReason(absl::AbortedError(absl::StrCat("session '", session_->name(),
                                                    "' was replaced or deleted during the export")),
                    reason::kSessionClosed);
}

absl::StatusOr<std::vector<Transition>> SessionManager::ExportCursor::Next() {
  std::vector<Transition> batch;
  size_t bytes = 0;
  if (next_ < end_) {
    absl::Status read =
        store_->ReadLog(session_->id(), next_, [&](int64_t index, const Transition& t) {
          // Later transitions were learned after the cut.
          if (index >= end_ || batch.size() == static_cast<size_t>(kChunkTransitions) ||
              bytes >= kChunkBytes) {
            return absl::CancelledError("batch");
          }
          bytes += (t.state.size() + t.next_state.size() + 2) * sizeof(double);
          batch.push_back(t);
          return absl::OkStatus();
        });
    if (!read.ok() && !(absl::IsCancelled(read) && read.message() == "batch")) {
      if (absl::Status s = CheckOpen(); !s.ok()) return s;
      return read;
    }
  }
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  if (batch.empty() && next_ < end_) {
    return absl::DataLossError(absl::StrCat("the log of session '", session_->name(), "' ends at ",
                                            next_, ", before the export's cut at ", end_));
  }
  next_ += static_cast<int64_t>(batch.size());
  return batch;
}

namespace {

// The checks of an import's header that need nothing else: its format, name and clients, and
// what the compacted rows left (SessionHeader's compacted_* and repeated_transitions), against
// the `staged` rows the stream held.
absl::Status CheckImportHeader(const SessionHeader& header, uint64_t staged) {
  if (header.format_version != kExportFormatVersion) {
    return absl::InvalidArgumentError(absl::StrCat("header.format_version ", header.format_version,
                                                   " is not supported (", kExportFormatVersion,
                                                   ")"));
  }
  if (absl::Status s = CheckName(header.name, "header.name"); !s.ok()) return s;
  absl::flat_hash_set<absl::string_view> clients;
  for (size_t i = 0; i < header.clients.size(); ++i) {
    const ClientMark& mark = header.clients[i];
    const std::string field = absl::StrCat("header.clients[", i, "]");
    if (absl::Status s = CheckName(mark.client_id, absl::StrCat(field, ".client_id")); !s.ok()) {
      return s;
    }
    if (!clients.insert(mark.client_id).second) {
      return InvalidField(absl::StrCat(field, ".client_id"), "is listed twice");
    }
    constexpr uint64_t kMaxNumber = (uint64_t{1} << 63) - 1;
    if (mark.control_step > kMaxNumber || mark.ingest_sequence > kMaxNumber) {
      return InvalidField(field, "numbers must be at most 2^63 - 1");
    }
  }
  if (staged != header.logged_transitions) {
    return absl::InvalidArgumentError(
        absl::StrCat("header.logged_transitions is ", header.logged_transitions,
                     " but the stream holds ", staged, " transitions"));
  }
  const double low = header.compacted_reward_min, high = header.compacted_reward_max;
  const bool none = low == std::numeric_limits<double>::infinity() &&
                    high == -std::numeric_limits<double>::infinity();
  if (!none && !(std::isfinite(low) && std::isfinite(high) && low <= high)) {
    return InvalidField("header.compacted_reward_min",
                        "and compacted_reward_max must both be set, finite, the least first");
  }
  if (none && header.compacted_repeats > 0) {
    return InvalidField("header.compacted_repeats",
                        "must be 0 without compacted_reward_min and compacted_reward_max");
  }
  for (size_t i = 0; i < header.repeated_transitions.size(); ++i) {
    const uint64_t index = header.repeated_transitions[i];
    if (index >= staged || (i > 0 && index <= header.repeated_transitions[i - 1])) {
      return InvalidField(absl::StrCat("header.repeated_transitions[", i, "]"),
                          "must ascend and be below header.logged_transitions");
    }
  }
  return absl::OkStatus();
}

// What the compacted rows left in the memory of the header's session, as its log's start.
LogStart ImportedStart(const SessionHeader& header) {
  LogStart start;
  start.repeats = static_cast<int64_t>(header.compacted_repeats);
  start.reward_min = header.compacted_reward_min;
  start.reward_max = header.compacted_reward_max;
  start.repeated.assign(header.repeated_transitions.begin(), header.repeated_transitions.end());
  return start;
}

}  // namespace

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Import(const SessionHeader& header,
                                                                int64_t staging, uint64_t staged) {
  if (absl::Status s = CheckImportHeader(header, staged); !s.ok()) return s;
  // Stored as Create stores options: every default chosen written out.
  absl::StatusOr<ChosenOptions> chosen =
      ChooseNewOptions(header.options, options_.capacity, header.logged_transitions);
  if (!chosen.ok()) return InField("header", chosen.status());
  if (absl::Status s = CheckPlanningTime(chosen->config, options_.max_planning_time,
                                         "header.options.agent.planning.time_us");
      !s.ok()) {
    return s;
  }
  absl::StatusOr<uint64_t> planned = Session::PlannedBytes(chosen->bytes, staged);
  if (!planned.ok()) return InField("header", planned.status());
  absl::MutexLock admin(&admin_mu_);
  absl::StatusOr<Reserved> reserved =
      Reserve({header.name, "header.name", header.request_id, "header.request_id", *planned});
  if (!reserved.ok()) return reserved.status();
  if (reserved->retried != nullptr) return reserved->retried;
  // Built from the staged rows and checked before the session is stored.
  const StagedSession stored{staging,           static_cast<int64_t>(staged),
                             header.name,       chosen->bytes,
                             header.request_id, ImportedStart(header)};
  SessionRecord probe;
  probe.name = header.name;
  probe.options = chosen->bytes;
  const auto read_rows = [&](const std::function<absl::Status(int64_t, const Transition&)>& fn) {
    return store_->ReadStaged(staging, stored.size, fn);
  };
  absl::StatusOr<std::unique_ptr<Session>> session =
      Build(probe, read_rows, header.agent_state, stored.start);
  if (!session.ok()) {
    // What the store would call damaged is, in an import, the client's request.
    const absl::Status& s = session.status();
    return InField("header", absl::IsDataLoss(s)
                                 ? WithField(absl::InvalidArgumentError(s.message()),
                                             FieldOf(s).value_or("agent_state"))
                                 : s);
  }
  CheckpointRecord checkpoint;
  checkpoint.agent_state = header.agent_state;
  checkpoint.log_size = stored.size;
  checkpoint.created_unix_micros = absl::ToUnixMicros(absl::Now());
  const ClientWatermarks watermarks = WatermarksOf(header.clients);
  absl::StatusOr<SessionRecord> record =
      store_->CreateSessionFromStaging(stored, checkpoint, watermarks);
  if (!record.ok()) return record.status();
  (*session)->Adopt(*record);
  for (const auto& [client, seq] : watermarks) (*session)->SetWatermark(client, seq);
  std::shared_ptr<Session> shared = *std::move(session);
  LogSession(ops::LogLevel::kInfo, "session_imported", *shared,
             {{"transitions", absl::StrCat(staged)}});
  reserved->reservation->Commit(shared);
  return shared;
}

}  // namespace dynamem::server
