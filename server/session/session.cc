#include "server/session/session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/approx/linear_q_function.h"
#include "core/rl/agent_factory.h"
#include "core/rl/model_based_agent.h"
#include "core/rl/tile_coded_q.h"
#include "proto/convert/status_details.h"
#include "proto/convert/stored_options.h"

namespace dynamem::server {
namespace {

// Raises `target` to at least `value`.
void RaiseTo(std::atomic<uint64_t>& target, uint64_t value) {
  uint64_t seen = target.load();
  while (seen < value && !target.compare_exchange_weak(seen, value)) {
  }
}

// Whether two vectors hold the same doubles bit for bit (-0.0 is not 0.0 here).
bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

constexpr int kMaxPredictQueries = 10000;
// Step and batch numbers are stored as SQLite's signed 64-bit integers: a larger one would come
// back negative after a restart and take the client's watermark back with it.
constexpr uint64_t kMaxNumber = uint64_t{std::numeric_limits<int64_t>::max()};

}  // namespace

absl::StatusOr<std::unique_ptr<Session>> Session::Create(const SessionRecord& record,
                                                         Store* store) {
  absl::StatusOr<SessionConfig> config = ConfigFromStoredOptions(record.options);
  if (!config.ok()) return config.status();
  auto task = std::make_unique<RemoteTask>(config->task);
  std::unique_ptr<TdAgent> agent;
  std::unique_ptr<LearnedModel> own_model;
  if (config->agent.has_value()) {
    absl::StatusOr<std::unique_ptr<TdAgent>> made =
        MakeAgent(*config->agent, *task, /*exact_dynamics=*/nullptr);
    if (!made.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("options.agent: ", made.status().message()));
    }
    agent = *std::move(made);
  }
  if (agent == nullptr || dynamic_cast<ModelBasedAgent*>(agent.get()) == nullptr) {
    absl::StatusOr<std::unique_ptr<LearnedModel>> model =
        LearnedModel::Create(*task, config->model);
    if (!model.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("options.model: ", model.status().message()));
    }
    own_model = *std::move(model);
  }
  return std::unique_ptr<Session>(new Session(record, std::move(config->task.names),
                                              std::move(task), std::move(agent),
                                              std::move(own_model), store));
}

namespace {

// What Session estimates a sample of a memory of these dimensions takes: its values and id, and
// about as much again for its place in the store and the tree.
uint64_t SampleBytes(int input_dim, int output_dim) {
  return 2 * static_cast<uint64_t>(input_dim + output_dim + 1) * sizeof(double);
}

}  // namespace

absl::StatusOr<uint64_t> Session::PlannedWeightBytes(absl::string_view options) {
  absl::StatusOr<SessionConfig> config = ConfigFromStoredOptions(options);
  if (!config.ok()) return config.status();
  if (!config->agent.has_value()) return 0;
  absl::StatusOr<uint64_t> weights = TileCodedQWeights(RemoteTask(config->task), config->agent->q);
  if (!weights.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("options.agent: ", weights.status().message()));
  }
  return *weights * sizeof(double);
}

absl::StatusOr<uint64_t> Session::PlannedBytes(absl::string_view options, uint64_t samples) {
  absl::StatusOr<uint64_t> bytes = PlannedWeightBytes(options);
  if (!bytes.ok()) return bytes.status();
  absl::StatusOr<SessionConfig> config = ConfigFromStoredOptions(options);
  if (!config.ok()) return config.status();
  const RemoteTask task(config->task);
  const LearnedModelOptions* model = &config->model;
  // A model-learning agent's own model holds the transitions (Create).
  if (config->agent.has_value() && UsesLearnedModel(config->agent->kind)) {
    model = &config->agent->model;
  }
  const uint64_t held =
      model->capacity == 0 ? samples : std::min<uint64_t>(samples, model->capacity);
  const int d = task.state_dim();
  const int a = task.action_dim();
  uint64_t per_sample = SampleBytes(d + a, d + 1);
  if (model->lead_ins) per_sample += SampleBytes(d + a, d);
  return *bytes + held * per_sample;
}

Session::Session(const SessionRecord& record, std::vector<std::string> state_names,
                 std::unique_ptr<RemoteTask> task, std::unique_ptr<TdAgent> agent,
                 std::unique_ptr<LearnedModel> own_model, Store* store)
    : id_(record.id),
      name_(record.name),
      created_unix_micros_(record.created_unix_micros),
      request_id_(record.request_id),
      options_(record.options),
      state_names_(std::move(state_names)),
      task_(std::move(task)),
      store_(store),
      agent_(std::move(agent)),
      own_model_(std::move(own_model)),
      durable_log_size_(std::make_shared<std::atomic<int64_t>>(0)),
      fault_(std::make_shared<StoreFault>()) {
  if (own_model_ != nullptr) {
    model_ = own_model_.get();
  } else {
    // A model-based agent made by MakeAgent over the session's model options: its model is the
    // LearnedModel of every real transition.
    model_ = &static_cast<LearnedModel&>(static_cast<ModelBasedAgent&>(*agent_).mutable_model());
  }
  values_.resize(task_->num_actions());
  if (agent_ != nullptr) {
    if (const auto* q = dynamic_cast<const LinearQFunction*>(&agent_->q_function())) {
      weight_bytes_ = uint64_t{q->projector().num_features()} *
                      static_cast<uint64_t>(q->num_actions()) * sizeof(double);
    }
  }
  absl::MutexLock lock(&mu_);
  if (agent_ != nullptr) {
    agent_->set_planning_proceed([this] {
      mu_.AssertHeld();  // every call of the agent holds it
      return BetweenPlans();
    });
  }
  Estimate();
}

bool Session::BetweenPlans() {
  if (stop_planning_.load() || PlanCut()) return false;
  const uint64_t arrived = reads_arrived_.load();
  if (reads_entered_.load() >= arrived) return true;
  yielding_ = true;
  mu_.Unlock();
  // Back once the reads that had arrived are in (they count themselves in holding mu_, so the
  // condition changes only under it), or planning is to stop.
  const auto let_in = [this, arrived] {
    return reads_entered_.load() >= arrived || stop_planning_.load();
  };
  mu_.LockWhen(absl::Condition(&let_in));
  yielding_ = false;
  return !stop_planning_.load() && !PlanCut();
}

void Session::ArriveWrite(absl::string_view key) {
  absl::MutexLock lock(&writers_mu_);
  ++waiting_writers_[key];
  writers_waiting_.fetch_add(1);
}

void Session::EnterWrite(absl::string_view key) {
  absl::MutexLock lock(&writers_mu_);
  const auto it = waiting_writers_.find(key);
  if (--it->second == 0) waiting_writers_.erase(it);
  writers_waiting_.fetch_sub(1);
}

bool Session::PlanCut() const {
  if (plan_cut_) return true;
  if (writers_waiting_.load() == 0) return false;
  absl::MutexLock lock(&writers_mu_);
  for (const auto& [key, n] : waiting_writers_) {
    if (key != planning_for_) return true;
  }
  return false;
}

void Session::Estimate() {
  const auto bytes = [](const Memory& memory) {
    const MemoryOptions& o = memory.options();
    return memory.size() * SampleBytes(o.input_dim, o.output_dim);
  };
  const TransitionModel& model = model_->transitions();
  uint64_t estimate = weight_bytes_ + bytes(model.forward_memory());
  if (model.has_lead_ins()) estimate += bytes(model.inverse_memory());
  {
    absl::MutexLock lock(&tally_mu_);
    // Unsigned arithmetic wraps: adding the difference also lowers the total.
    if (tally_ != nullptr) *tally_ += estimate - estimated_bytes_.load();
    estimated_bytes_ = estimate;
  }
  const size_t capacity = model.forward_memory().options().capacity;
  memory_full_ = capacity != 0 && model.forward_memory().size() >= capacity;
}

void Session::CountInto(std::shared_ptr<std::atomic<uint64_t>> total) {
  absl::MutexLock lock(&tally_mu_);
  if (tally_ != nullptr) *tally_ -= estimated_bytes_.load();
  tally_ = std::move(total);
  if (tally_ != nullptr) *tally_ += estimated_bytes_.load();
}

SessionInfo Session::info() const {
  return {static_cast<uint64_t>(id_), name_, options_, created_unix_micros_};
}

void Session::Adopt(const SessionRecord& record) {
  id_ = record.id;
  created_unix_micros_ = record.created_unix_micros;
  request_id_ = record.request_id;
}

absl::Status Session::CheckOpen() const {
  if (!closed_) return absl::OkStatus();
  if (!closed_as_.ok()) return closed_as_;
  return WithReason(
      absl::NotFoundError(absl::StrCat(
          "session '", name_, "' was deleted or replaced (or its delete failed: retry it)")),
      reason::kSessionClosed);
}

absl::Status Session::CheckWritable() const {
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  absl::MutexLock lock(&fault_->mu);
  if (fault_->status.ok()) return absl::OkStatus();
  // UNAVAILABLE: the daemon reloads the session by itself once the store takes writes again.
  return WithRetryDelay(
      WithReason(
          absl::UnavailableError(absl::StrCat(
              "session '", name_, "' could not store its transitions (", fault_->status.message(),
              "): it learns nothing more until dynamemd has reloaded it from the store "
              "(within a second once the store takes writes again); then resend from "
              "your durable step")),
          reason::kStoreUnavailable),
      absl::Seconds(1));
}

namespace {

absl::Status CheckStateOf(int dim, absl::Span<const double> state, absl::string_view field) {
  if (state.size() != static_cast<size_t>(dim)) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " has ", state.size(), " values; the session's state has ", dim));
  }
  for (int i = 0; i < dim; ++i) {
    if (!std::isfinite(state[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "] must be finite, got ", state[i]));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckActionOf(int n, int action, absl::string_view field) {
  if (action < 0 || action >= n) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " must be an action index in [0, ", n, "), got ", action));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status Session::CheckState(absl::Span<const double> state, absl::string_view field) const {
  return CheckStateOf(task_->state_dim(), state, field);
}

absl::Status Session::CheckAction(int action, absl::string_view field) const {
  return CheckActionOf(task_->num_actions(), action, field);
}

absl::Status Session::CheckTransitions(const Task& task, absl::Span<const Transition> transitions) {
  for (size_t i = 0; i < transitions.size(); ++i) {
    const Transition& in = transitions[i];
    const std::string field = absl::StrCat("transitions[", i, "]");
    const int dim = task.state_dim();
    if (absl::Status s = CheckStateOf(dim, in.state, absl::StrCat(field, ".state")); !s.ok()) {
      return s;
    }
    if (absl::Status s = CheckStateOf(dim, in.next_state, absl::StrCat(field, ".next_state"));
        !s.ok()) {
      return s;
    }
    if (absl::Status s =
            CheckActionOf(task.num_actions(), in.action, absl::StrCat(field, ".action"));
        !s.ok()) {
      return s;
    }
    if (!std::isfinite(in.reward)) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".reward must be finite, got ", in.reward));
    }
    if (in.ending != Ending::kUnsaid && !in.terminal) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".ending says how a terminal transition ended: set terminal too"));
    }
  }
  return absl::OkStatus();
}

std::shared_ptr<Session::Client> Session::GetClient(absl::string_view key) {
  std::shared_ptr<Client>& client = clients_[key];
  if (client == nullptr) client = std::make_shared<Client>(key);
  client->last_seen = absl::Now();
  return client;
}

absl::StatusOr<size_t> Session::ExpireClients(
    absl::Time seen_before,
    absl::FunctionRef<absl::Status(const std::vector<std::string>& keys)> forget) {
  absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  std::vector<std::string> keys;
  {
    absl::MutexLock streams_lock(&streams_mu_);
    for (const auto& [key, client] : clients_) {
      if (client->last_seen < seen_before && client != pending_ && !streams_.contains(key) &&
          client->durable.load() >= client->last) {
        keys.push_back(key);
      }
    }
  }
  if (keys.empty()) return 0;
  if (absl::Status s = forget(keys); !s.ok()) return s;
  for (const std::string& key : keys) clients_.erase(key);
  return keys.size();
}

void Session::RestoreCounters(int64_t steps, int64_t episodes, int64_t ingested) {
  absl::MutexLock lock(&mu_);
  steps_ = static_cast<uint64_t>(steps);
  episodes_ = static_cast<uint64_t>(episodes);
  ingested_ = static_cast<uint64_t>(ingested);
}

void Session::SetWatermark(absl::string_view client_key, int64_t durable) {
  absl::MutexLock lock(&mu_);
  std::shared_ptr<Client> client = GetClient(client_key);
  client->last = std::max<uint64_t>(client->last, durable);
  RaiseTo(client->durable, durable);
}

absl::Status Session::ObserveOwn(const Transition& t) {
  if (own_model_ == nullptr) return absl::OkStatus();
  return own_model_->Observe(t.state, t.action, t.reward, t.next_state, t.termination());
}

absl::StatusOr<int64_t> Session::Replay(const LogReader& read_log, const LogStart& start) {
  absl::MutexLock lock(&mu_);
  int64_t end = start.index;
  size_t next_repeated = 0;  // into start.repeated
  model_->DeferIndexing();
  model_->RestoreObserved(start.repeats, start.reward_min, start.reward_max);
  absl::Status read = read_log([&](int64_t index, const Transition& t) -> absl::Status {
    mu_.AssertHeld();  // held above (for -Wthread-safety)
    while (next_repeated < start.repeated.size() && start.repeated[next_repeated] < index) {
      ++next_repeated;
    }
    if (next_repeated < start.repeated.size() && start.repeated[next_repeated] == index) {
      // A repeat when it was learned, of a transition that may be gone from the log.
      model_->RestoreObserved(1, t.reward, t.reward);
      Track(index, 1, model_->repeats() - 1);
    } else {
      const int64_t repeats_before = model_->repeats();
      if (absl::Status s =
              model_->Observe(t.state, t.action, t.reward, t.next_state, t.termination());
          !s.ok()) {
        return absl::DataLossError(absl::StrCat("transition ", index, ": ", s.message()));
      }
      Track(index, 1, repeats_before);
    }
    end = index + 1;
    return absl::OkStatus();
  });
  learned_ = end;
  // A log holding rows before what the memory holds (not compacted yet): the next checkpoint
  // compacts it.
  if (tracked_ && !stored_at_.empty() && stored_at_.front() > start.index) dirty_ = true;
  model_->IndexDeferred();
  Estimate();
  if (!read.ok()) return read;
  return end;
}

void Session::Track(int64_t first, size_t n, int64_t repeats_before) {
  if (!tracked_) return;
  if (model_->transitions().forward_memory().options().capacity == 0) {
    tracked_ = false;  // every row stays: nothing to track
    return;
  }
  const int64_t repeats = model_->repeats() - repeats_before;
  if (repeats != 0 && repeats != static_cast<int64_t>(n)) {
    tracked_ = false;
    stored_at_.clear();
    repeated_.clear();
    return;
  }
  for (size_t i = 0; i < n; ++i) {
    (repeats == 0 ? stored_at_ : repeated_).push_back(first + static_cast<int64_t>(i));
  }
  while (stored_at_.size() > model_->size()) stored_at_.pop_front();
}

absl::Status Session::RestoreAgent(absl::string_view agent_state) {
  absl::MutexLock lock(&mu_);
  // No checkpoint yet (a crash before the first one): the agent starts afresh over the memory.
  if (agent_state.empty()) return absl::OkStatus();
  if (agent_ == nullptr) {
    return absl::DataLossError(
        absl::StrCat("session '", name_, "': agent state given for a session without agent"));
  }
  return agent_->RestoreState(agent_state);
}

void Session::Append(const std::shared_ptr<Client>& client, absl::string_view key, uint64_t seq,
                     std::vector<Transition> rows, std::function<void(absl::Status)> then) {
  const int64_t n = static_cast<int64_t>(rows.size());
  learned_ += n;
  dirty_ = true;
  store_->Append(id_, std::string(key), static_cast<int64_t>(seq), std::move(rows),
                 [client, seq, n, log_size = durable_log_size_, fault = fault_,
                  then = std::move(then)](absl::Status status) {
                   if (status.ok()) {
                     *log_size += n;
                     RaiseTo(client->durable, seq);
                   } else {
                     absl::MutexLock lock(&fault->mu);
                     if (fault->status.ok()) fault->status = status;
                   }
                   if (then) then(std::move(status));
                 });
}

absl::StatusOr<std::shared_ptr<Session::Client>> Session::StreamClient(absl::string_view key,
                                                                       uint64_t stream) {
  std::shared_ptr<Client> client = GetClient(key);
  absl::MutexLock lock(&streams_mu_);
  const auto it = streams_.find(key);
  if (stream != 0 && (it == streams_.end() || it->second != stream)) {
    return WithReason(absl::AbortedError(absl::StrCat(
                          "client_id '", key.substr(2),
                          "' was taken over by another stream (take_over): this stream ends")),
                      reason::kClientTakenOver);
  }
  return client;
}

absl::Status Session::Attach(absl::string_view client_key, uint64_t stream, bool take_over) {
  // A read of the session's state (streams_ has a lock of its own): a plan lets it in.
  ArriveRead();
  absl::MutexLock lock(&mu_);
  EnterRead();
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  absl::MutexLock streams_lock(&streams_mu_);
  uint64_t& holder = streams_[client_key];
  if (holder != 0 && holder != stream && !take_over) {
    return WithReason(
        absl::FailedPreconditionError(absl::StrCat(
            "client_id '", client_key.substr(2),
            "' is driven by another open stream: give each robot its own client_id, or set "
            "take_over to end the other stream (a reconnecting robot whose old stream is "
            "broken)")),
        reason::kClientIdInUse);
  }
  holder = stream;
  return absl::OkStatus();
}

void Session::Detach(absl::string_view client_key, uint64_t stream) {
  absl::MutexLock lock(&streams_mu_);
  const auto it = streams_.find(client_key);
  if (it != streams_.end() && it->second == stream) streams_.erase(it);
}

absl::Status Session::CheckStep(const ControlStep& request) const {
  const bool ends = request.terminal || request.truncated;
  if (absl::Status s = CheckState(request.state, "state"); !s.ok()) return s;
  if (request.step == 0 || request.step > kMaxNumber) {
    return absl::InvalidArgumentError(absl::StrCat(
        "step must be in [1, 2^63 - 1] (steps are numbered from 1), got ", request.step));
  }
  if (request.episode_start && ends) {
    return absl::InvalidArgumentError(
        "episode_start cannot be combined with terminal or truncated (an episode needs a step)");
  }
  if (request.terminal && request.truncated) {
    return absl::InvalidArgumentError("terminal and truncated are exclusive");
  }
  if (request.ending != Ending::kUnsaid && !request.terminal) {
    return absl::InvalidArgumentError("ending says how a terminal step ended: set terminal too");
  }
  if (!request.episode_start) {
    if (!std::isfinite(request.reward)) {
      return absl::InvalidArgumentError(
          absl::StrCat("reward must be finite, got ", request.reward));
    }
    if (absl::Status s = CheckState(request.previous_state, "previous_state"); !s.ok()) return s;
    if (absl::Status s = CheckAction(request.previous_action, "previous_action"); !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
}

absl::Status Session::AnswerResent(const Client& client, const ControlStep& request,
                                   ControlAnswer* answer) {
  const bool ends = request.terminal || request.truncated;
  // A resent step: already learned and stored. The newest is answered as it was (its answer
  // was lost with the stream, and the client will apply and echo it: the episode holds it);
  // an older one, whose answer the client no longer uses, with the policy's action.
  int action = -1;
  if (request.step == client.last) {
    action = client.last_action;
  } else if (!ends) {
    absl::StatusOr<int> a = agent_->Act(request.state, /*explore=*/true, absl::MakeSpan(values_));
    if (!a.ok()) return a.status();
    action = *a;
  }
  answer->action = action;
  answer->durable_step = client.durable.load();
  return absl::OkStatus();
}

absl::StatusOr<int> Session::TakeStep(Client* client, const ControlStep& request,
                                      std::vector<Transition>* rows) {
  constexpr TdAgent::Learning kDeferred = TdAgent::Learning::kDeferred;
  const bool ends = request.terminal || request.truncated;
  const absl::Span<const double> state(request.state);
  int action = -1;
  if (request.episode_start) {
    absl::StatusOr<int> a = agent_->Start(client->episode, state, kDeferred);
    if (!a.ok()) return a.status();
    action = *a;
    client->in_episode = true;
    ++episodes_;
  } else {
    Transition t;
    t.state = request.previous_state;
    t.action = request.previous_action;
    t.reward = request.reward;
    t.next_state.assign(state.begin(), state.end());
    t.terminal = request.terminal;
    t.ending = request.ending;
    // The agent's own pending (state, action) is the one a client that applied the answer
    // echoes: it learns from it. A client that reports another (it applied another action, an
    // override, or re-estimated the state it was in) made another transition: it is learned as
    // it stands, like one outside an episode, so that the model learns what the log stores
    // (bit for bit: a restart replays the log).
    if (client->in_episode &&
        (t.action != client->last_action || !SameBits(t.state, client->last_state))) {
      client->in_episode = false;
    }
    if (client->in_episode) {
      if (ends) {
        if (absl::Status s = agent_->End(client->episode, t.reward, state, t.termination());
            !s.ok()) {
          return s;
        }
        client->in_episode = false;
      } else {
        absl::StatusOr<int> a = agent_->Step(client->episode, t.reward, state, kDeferred);
        if (!a.ok()) return a.status();
        action = *a;
      }
    } else {
      // No episode here for this client (the daemon restarted, or the session was restored): the
      // transition is learned as it stands and, if the episode goes on, a new one begins.
      if (absl::Status s =
              agent_->LearnTransition(t.state, t.action, t.reward, state, t.termination());
          !s.ok()) {
        return s;
      }
      if (!ends) {
        absl::StatusOr<int> a = agent_->Start(client->episode, state, kDeferred);
        if (!a.ok()) return a.status();
        action = *a;
        client->in_episode = true;
        ++episodes_;
      }
    }
    rows->push_back(std::move(t));
  }
  return action;
}

absl::Status Session::Control(absl::string_view client_key, const ControlStep& request,
                              ControlAnswer* answer, uint64_t stream) {
  if (absl::Status s = CheckStep(request); !s.ok()) return s;
  ArriveWrite(client_key);
  absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
  EnterWrite(client_key);
  if (absl::Status s = CheckWritable(); !s.ok()) return s;
  if (agent_ == nullptr) {
    return WithReason(
        absl::FailedPreconditionError(absl::StrCat(
            "session '", name_, "' has no agent (ALGORITHM_NONE): use Ingest, Predict and LeadIn")),
        reason::kNoAgent);
  }
  LearnPendingLocked(client_key);
  absl::StatusOr<std::shared_ptr<Client>> held = StreamClient(client_key, stream);
  if (!held.ok()) return held.status();
  std::shared_ptr<Client> client = *std::move(held);
  if (!client->error.ok()) return std::exchange(client->error, absl::OkStatus());
  *answer = ControlAnswer();
  answer->step = request.step;
  if (request.step <= client->last) return AnswerResent(*client, request, answer);

  const bool ends = request.terminal || request.truncated;
  const AgentCounters before = agent_->counters();
  const auto start = std::chrono::steady_clock::now();
  std::vector<Transition> rows;
  absl::StatusOr<int> action = TakeStep(client.get(), request, &rows);
  if (!action.ok()) return action.status();
  client->last = request.step;
  client->last_action = *action;
  client->last_state = request.state;
  client->pending_rows = std::move(rows);
  client->pending_step = request.step;
  client->pending_us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
  Count(*client, before);
  pending_ = client;
  has_pending_ = true;
  // An episode's last step has no action to hurry: its answer waits for its learning, so that
  // the episode's answers count all of it.
  if (ends) LearnPendingLocked();

  answer->action = *action;
  answer->model_updates = static_cast<uint32_t>(std::exchange(client->unreported_updates, 0));
  answer->model_discarded = static_cast<uint32_t>(std::exchange(client->unreported_discarded, 0));
  answer->durable_step = client->durable.load();
  return absl::OkStatus();
}

void Session::Count(Client& client, const AgentCounters& before) {
  const AgentCounters& after = agent_->counters();
  client.unreported_updates += static_cast<uint64_t>(after.model_updates - before.model_updates);
  client.unreported_discarded +=
      static_cast<uint64_t>(after.model_discarded - before.model_discarded);
}

void Session::LearnPendingLocked(absl::string_view caller) {
  if (pending_ == nullptr || closed_) return;  // Close drops it; see there
  const std::shared_ptr<Client> client = std::move(pending_);
  pending_ = nullptr;
  has_pending_ = false;
  const AgentCounters before = agent_->counters();
  const int64_t repeats_before = model_->repeats();
  const auto start = std::chrono::steady_clock::now();
  // Counted before the learning, whose planning lets reads in between model transitions: they
  // see the step that was answered as learned (its real update precedes the planning).
  const bool counts = !client->pending_rows.empty();
  if (counts) ++steps_;
  planning_for_ = client->key;
  plan_cut_ = !caller.empty() && caller != client->key;
  absl::Status s = agent_->Learn(client->episode);
  plan_cut_ = false;
  for (const Transition& t : client->pending_rows) {
    if (s.ok()) s = ObserveOwn(t);
  }
  Count(*client, before);
  if (!s.ok()) {
    // Not stored either: a transition in the log that the model refused would fail the replay.
    if (counts) --steps_;
    client->error = std::move(s);
    client->pending_rows.clear();
    return;
  }
  const double us =
      client->pending_us +
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
  step_us_sum_ += us;
  step_us_max_ = std::max(step_us_max_, us);
  ++timed_steps_;
  Track(learned_, client->pending_rows.size(), repeats_before);
  Append(client, client->key, client->pending_step, std::exchange(client->pending_rows, {}),
         nullptr);
  Estimate();
}

void Session::LearnPending() {
  if (!has_pending_.load()) return;  // the common case for the readers: no lock taken
  absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
  LearnPendingLocked();
}

void Session::WhenDurable(absl::string_view client_key, std::function<void(absl::Status)> then) {
  absl::Status status;
  {
    absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
    status = CheckWritable();
    if (status.ok()) LearnPendingLocked();
    std::shared_ptr<Client> client = GetClient(client_key);
    if (status.ok()) status = std::exchange(client->error, absl::OkStatus());
    if (status.ok() && client->last > client->durable.load()) {
      // An empty append commits after the client's earlier ones (a session's appends commit in
      // order).
      Append(client, client_key, client->last, {}, std::move(then));
      return;
    }
  }
  then(std::move(status));
}

absl::Status Session::Ingest(absl::string_view client_key, uint64_t sequence,
                             std::vector<Transition> transitions,
                             std::function<void(absl::Status, uint64_t)> on_durable,
                             uint64_t stream) {
  if (sequence == 0 || sequence > kMaxNumber) {
    return absl::InvalidArgumentError(absl::StrCat(
        "sequence must be in [1, 2^63 - 1] (batches are numbered from 1), got ", sequence));
  }
  if (absl::Status s = CheckTransitions(*task_, transitions); !s.ok()) return s;

  {
    ArriveWrite(client_key);
    absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
    EnterWrite(client_key);
    if (absl::Status s = CheckWritable(); !s.ok()) return s;
    LearnPendingLocked(client_key);
    absl::StatusOr<std::shared_ptr<Client>> held = StreamClient(client_key, stream);
    if (!held.ok()) return held.status();
    std::shared_ptr<Client> client = *std::move(held);
    if (sequence > client->last) {
      return LearnBatch(client, client_key, sequence, std::move(transitions),
                        std::move(on_durable));
    }
    // Resent: record nothing new, but ack only once the original is durable. An empty append
    // commits after it (appends of a session commit in order).
    if (sequence > client->durable.load()) {
      Append(client, client_key, client->last, {},
             [on_durable](absl::Status s) { on_durable(std::move(s), 0); });
      return absl::OkStatus();
    }
  }
  // Durable already: acknowledged at once, outside the lock (the callback may take others).
  on_durable(absl::OkStatus(), 0);
  return absl::OkStatus();
}

absl::Status Session::LearnBatch(const std::shared_ptr<Client>& client,
                                 absl::string_view client_key, uint64_t sequence,
                                 std::vector<Transition> rows,
                                 std::function<void(absl::Status, uint64_t)> on_durable) {
  for (size_t i = 0; i < rows.size(); ++i) {
    const Transition& t = rows[i];
    const int64_t repeats_before = model_->repeats();
    absl::Status s = agent_ != nullptr ? agent_->LearnTransition(t.state, t.action, t.reward,
                                                                 t.next_state, t.termination())
                                       : absl::OkStatus();
    if (s.ok()) s = ObserveOwn(t);
    if (!s.ok()) return s;  // unreachable after Ingest's checks; never half a batch silently
    Track(learned_ + static_cast<int64_t>(i), 1, repeats_before);
  }
  ingested_ += rows.size();
  Estimate();
  client->last = sequence;
  const uint64_t n = rows.size();
  Append(client, client_key, sequence, std::move(rows), [on_durable, n](absl::Status s) {
    // Counted before s moves: the order of a call's arguments is the compiler's.
    const uint64_t stored = s.ok() ? n : 0;
    on_durable(std::move(s), stored);
  });
  return absl::OkStatus();
}

absl::StatusOr<ActAnswer> Session::Act(absl::Span<const double> state, bool explore) {
  if (absl::Status s = CheckState(state, "state"); !s.ok()) return s;
  ArriveRead();
  absl::MutexLock lock(&mu_);
  EnterRead();
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  if (agent_ == nullptr) {
    return WithReason(absl::FailedPreconditionError(
                          absl::StrCat("session '", name_, "' has no agent (ALGORITHM_NONE)")),
                      reason::kNoAgent);
  }
  LearnPendingLocked();
  absl::StatusOr<int> action = agent_->Act(state, explore, absl::MakeSpan(values_));
  if (!action.ok()) return action.status();
  return ActAnswer{*action, values_};
}

absl::StatusOr<std::vector<ForwardAnswer>> Session::Predict(
    absl::Span<const PredictQuery> queries) {
  if (queries.size() > static_cast<size_t>(kMaxPredictQueries)) {
    return absl::InvalidArgumentError(
        absl::StrCat("queries has ", queries.size(), " entries, at most ", kMaxPredictQueries));
  }
  for (size_t i = 0; i < queries.size(); ++i) {
    const std::string field = absl::StrCat("queries[", i, "]");
    if (absl::Status s = CheckState(queries[i].state, absl::StrCat(field, ".state")); !s.ok()) {
      return s;
    }
    if (absl::Status s = CheckAction(queries[i].action, absl::StrCat(field, ".action")); !s.ok()) {
      return s;
    }
  }
  LearnPending();
  ArriveRead();
  absl::ReaderMutexLock lock(&mu_);
  EnterRead();
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  std::vector<ForwardAnswer> predictions;
  predictions.reserve(queries.size());
  for (const PredictQuery& q : queries) {
    absl::StatusOr<ForwardAnswer> p = model_->Describe(q.state, q.action);
    if (!p.ok()) return p.status();
    predictions.push_back(*std::move(p));
  }
  return predictions;
}

absl::StatusOr<std::vector<LeadInAnswer>> Session::LeadIn(absl::Span<const double> target) {
  if (absl::Status s = CheckState(target, "target"); !s.ok()) return s;
  LearnPending();
  ArriveRead();
  absl::ReaderMutexLock lock(&mu_);
  EnterRead();
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  return model_->DescribeLeadIns(target);
}

SessionStats Session::Stats() {
  LearnPending();
  ArriveRead();
  absl::ReaderMutexLock lock(&mu_);
  EnterRead();
  SessionStats stats;
  stats.memory_samples = model_->size();
  stats.repeats = static_cast<uint64_t>(model_->repeats());
  stats.logged_transitions = static_cast<uint64_t>(durable_log_size_->load());
  stats.steps = steps_;
  stats.episodes = episodes_;
  stats.ingested = ingested_;
  if (agent_ != nullptr) {
    const AgentCounters& c = agent_->counters();
    stats.real_updates = static_cast<uint64_t>(c.real_updates);
    stats.model_updates = static_cast<uint64_t>(c.model_updates);
    stats.discarded = static_cast<uint64_t>(c.model_discarded);
    stats.refused_updates = static_cast<uint64_t>(c.refused_updates);
    if (c.q_min <= c.q_max) {
      stats.q_min = c.q_min;
      stats.q_max = c.q_max;
    }
    stats.epsilon = agent_->epsilon();
  }
  stats.mean_step_us = timed_steps_ > 0 ? step_us_sum_ / timed_steps_ : 0.0;
  stats.max_step_us = step_us_max_;
  stats.last_checkpoint_unix_micros = last_checkpoint_.load();
  stats.estimated_bytes = estimated_bytes_.load();
  return stats;
}

std::vector<std::pair<std::vector<double>, std::vector<double>>> Session::MemorySamples() {
  LearnPending();
  absl::ReaderMutexLock lock(&mu_);
  std::vector<std::pair<std::vector<double>, std::vector<double>>> samples;
  model_->transitions().forward_memory().ForEach(
      [&](SampleId, absl::Span<const double> input, absl::Span<const double> output) {
        samples.emplace_back(std::vector<double>(input.begin(), input.end()),
                             std::vector<double>(output.begin(), output.end()));
      });
  return samples;
}

Session::Numbering Session::ClientNumbering(absl::string_view client_key) {
  LearnPending();
  ArriveRead();
  absl::ReaderMutexLock lock(&mu_);
  EnterRead();
  const auto it = clients_.find(client_key);
  if (it == clients_.end()) return {};
  return {it->second->last, it->second->durable.load()};
}

absl::StatusOr<Session::Cut> Session::TakeCut(bool for_checkpoint) {
  absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
  // A session ahead of its log must not checkpoint (or snapshot, or export) what it learned.
  if (absl::Status s = CheckWritable(); !s.ok()) return s;
  LearnPendingLocked();
  Cut cut;
  cut.log_size = learned_;
  cut.steps = static_cast<int64_t>(steps_);
  cut.episodes = static_cast<int64_t>(episodes_);
  cut.ingested = static_cast<int64_t>(ingested_);
  // Every accepted step and batch is learned, so in the log's first log_size rows.
  for (const auto& [key, client] : clients_) {
    if (client->last > 0) cut.watermarks.emplace_back(key, static_cast<int64_t>(client->last));
  }
  std::sort(cut.watermarks.begin(), cut.watermarks.end());
  if (agent_ != nullptr) {
    if (absl::Status s = agent_->SaveState(&cut.agent_state); !s.ok()) return s;
  }
  if (for_checkpoint && tracked_) {
    // The memory holds the rows from its oldest sample's on; a repeat before it is counted in
    // `repeats`, and one after it listed (replayed as a repeat).
    LogStart trim;
    trim.index = stored_at_.empty() ? learned_ : stored_at_.front();
    while (!repeated_.empty() && repeated_.front() < trim.index) repeated_.pop_front();
    trim.repeated.assign(repeated_.begin(), repeated_.end());
    trim.repeats = model_->repeats() - static_cast<int64_t>(trim.repeated.size());
    trim.reward_min = model_->reward_min();
    trim.reward_max = model_->reward_max();
    cut.trim = std::move(trim);
  }
  if (for_checkpoint) dirty_ = false;
  return cut;
}

bool Session::closed() const {
  ArriveRead();
  absl::ReaderMutexLock lock(&mu_);
  EnterRead();
  return closed_;
}

void Session::Close() {
  stop_planning_ = true;  // a plan in progress ends at its next model transition
  absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
  closed_ = true;
  pending_ = nullptr;
  has_pending_ = false;
}

absl::Status Session::CloseReplacing(absl::FunctionRef<absl::Status()> replace,
                                     absl::Status closed_as) {
  absl::MutexLock lock(&mu_, absl::Condition(this, &Session::NotYielding));
  if (absl::Status s = CheckOpen(); !s.ok()) return s;
  LearnPendingLocked();
  if (absl::Status s = replace(); !s.ok()) return s;
  closed_ = true;
  closed_as_ = std::move(closed_as);
  return absl::OkStatus();
}

absl::Status Session::store_fault() const {
  absl::MutexLock lock(&fault_->mu);
  return fault_->status;
}

}  // namespace dynamem::server
