// Session: one learning context of the daemon, shared by every client that names it: the task
// (state space, actions, goal) from the session's options, the LLR model of every real transition,
// and optionally an agent (SARSA, Q-learning, Dyna, prioritized sweeping, Look-Ahead Dyna) that
// learns from the Control streams and the Ingest batches. Several robots may drive one session at
// once: each Control client has its own episode while the value function and the model are
// shared, and every change happens under the session's mutex, so the answers are those of some
// serial order of the requests.
//
// Answer first, learn after: a Control step is answered as soon as its action is chosen (the
// agent draws it before the step's update, TdAgent::Learning), and the step's learning (the real
// update, the planning, the model, the log) is made by LearnPending once the answer is on its
// way, or by whichever call of the session comes first: every call makes a pending step first,
// so the session learns the steps in the order it answered them and nobody sees a state without
// a step that was answered. The robot's latency is then the transport's plus the choice of an
// action, while the learning overlaps the robot's own step.
//
// Planning lets reads in: between two model transitions of a step's planning, the planning call
// gives the session's mutex up while reads that arrived take it (Predict, LeadIn, Act, GetStats,
// GetClient answer within a model transition of a plan of any length). Another client's step or
// batch ends the plan instead: a plan is cut at its next model transition once a Control or
// Ingest of another client waits for the session, and a step's learning made on another client's
// call plans nothing, so that every robot's answer waits for at most one model transition of a
// plan that is not its own, and the learning is that of a serial order still. The client's own
// next step waits for its plan, so a session driven by one client learns as if in process. Other
// calls that change the session (checkpoints) wait for the plan to end. Close and StopPlanning
// end a plan at its next model transition.
//
// Durability: every real transition is appended, in the order it was learned, to the session's
// log in the Store (group commit); a request is answered without waiting for the disk, and the
// durable watermark of its client (the highest step or batch number committed) is tracked from
// the store's callbacks. Resent steps and batches (numbers not above the client's last accepted
// one) are not learned or stored again. An append that fails to commit (a full disk) leaves the
// session ahead of its log: from then on it refuses to learn, store or checkpoint
// (UNAVAILABLE with the cause, a transient error; reads still answer), the store refuses its
// later appends, and no watermark passes the lost rows, until the session is reloaded from the
// store (by the SessionManager once the store takes writes again, a restart of the daemon, or a
// snapshot restored over it); clients then resend from their durable watermark.
//
// Owns its task, model and agent; borrows the Store (it must outlive the session and every
// append the session made). Thread-safe: all public methods may be called concurrently.
#ifndef DYNAMEM_SERVER_SESSION_SESSION_H_
#define DYNAMEM_SERVER_SESSION_SESSION_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "core/model/llr_model.h"
#include "core/rl/learned_model.h"
#include "core/rl/remote_task.h"
#include "core/rl/td_agent.h"
#include "server/session/manager_calls.h"
#include "server/session/session_calls.h"
#include "server/store/store.h"

namespace dynamem::server {

class Session {
 public:
  // A session of `record`, its options being record.options (the serialized
  // dynamem.v1.SessionOptions, decoded by proto/convert/stored_options.h): INVALID_ARGUMENT
  // (the field under "options.") when they are invalid, DATA_LOSS when they do not parse.
  static absl::StatusOr<std::unique_ptr<Session>> Create(const SessionRecord& record, Store* store);
  // The estimated_bytes() a session of `options` (as in a record) will have once `samples`
  // transitions are replayed into it, found from the options alone, before anything is
  // allocated: for the daemon's memory budget. The errors of Create.
  static absl::StatusOr<uint64_t> PlannedBytes(absl::string_view options, uint64_t samples);
  // The weight_bytes() of a session of `options`, the part of PlannedBytes a checkpoint or a
  // snapshot encodes once more while it runs. The errors of Create.
  static absl::StatusOr<uint64_t> PlannedWeightBytes(absl::string_view options);
  // The checks of an Ingest batch against a session of `task` (every size, every value finite,
  // the actions in range), for batches checked before their session exists (an import): errors
  // name the transition's field ("transitions[3].state").
  static absl::Status CheckTransitions(const Task& task, absl::Span<const Transition> transitions);
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  // Gives a session built from a probe record (to check a snapshot or an import completely
  // before anything is stored) the id and creation time the store then assigned. Only before the
  // session is shared: id() is read without a lock.
  void Adopt(const SessionRecord& record);

  int64_t id() const { return id_; }
  const std::string& name() const { return name_; }
  // The request_id of the call that created or restored the session (empty: none).
  const std::string& request_id() const { return request_id_; }
  // The serialized dynamem.v1.SessionOptions it was made of.
  const std::string& options() const { return options_; }
  int64_t created_unix_micros() const { return created_unix_micros_; }
  // Its id, name, options and creation time, as the API shows a session.
  SessionInfo info() const;

  // Rebuilding after a restart or from a snapshot: `read_log` calls its argument with every
  // stored transition in log order (as Store::ReadLog does), and the model stores each one (the
  // agent does not learn from them), streaming: nothing is buffered, and the kd-trees are built
  // once at the end (LearnedModel::DeferIndexing). A compacted log is read from `start` on, with
  // what the rows gone left in the model (LogStart), so that the memory, its repeats and its
  // reward range come out as a replay of the whole log would leave them. Returns the log's end
  // (the index after the last transition read; start.index when none); DATA_LOSS naming the log
  // index for a transition the model refuses, or read_log's error. Then RestoreAgent puts back
  // the agent's learned state.
  using LogReader = std::function<absl::Status(
      const std::function<absl::Status(int64_t index, const Transition&)>&)>;
  absl::StatusOr<int64_t> Replay(const LogReader& read_log, const LogStart& start = LogStart());
  absl::Status RestoreAgent(absl::string_view agent_state);
  // The durable watermarks of the session's clients, as the store has them.
  void SetWatermark(absl::string_view client_key, int64_t durable);
  // Stats' counters as a checkpoint kept them.
  void RestoreCounters(int64_t steps, int64_t episodes, int64_t ingested);
  // The log's length on disk (after Replay).
  void SetLogSize(int64_t log_size) { *durable_log_size_ = log_size; }

  // Binds `client_key` to the stream `stream` (a number unique per stream, > 0), so that one
  // stream at a time drives a client: FAILED_PRECONDITION (CLIENT_ID_IN_USE) while another
  // holds it, unless `take_over`, which moves it here; the other stream's next Control or
  // Ingest then answers ABORTED (CLIENT_TAKEN_OVER). Detach lets it go if `stream` holds it.
  absl::Status Attach(absl::string_view client_key, uint64_t stream, bool take_over);
  void Detach(absl::string_view client_key, uint64_t stream);

  // One step of a control loop; `client_key` identifies the loop (dedup and its episode) and
  // `stream` the stream it came on (0: no stream, for callers in process; else it must hold
  // the client, see Attach).
  // INVALID_ARGUMENT names the request field; FAILED_PRECONDITION for a session without agent.
  // A step that goes on with an action leaves its learning pending (see the top): the caller
  // sends the answer, then calls LearnPending. The answer's model_updates and model_discarded
  // count what was made for this client since its previous answer (the pending learning of its
  // previous step, and this step's own when it ends the episode), so that an episode's answers
  // add up to its learning. An error of the learning of an answered step comes back from the
  // client's next Control (or WhenDurable).
  absl::Status Control(absl::string_view client_key, const ControlStep& request,
                       ControlAnswer* answer, uint64_t stream = 0);
  // Makes the pending step's learning, if there is one.
  void LearnPending() ABSL_LOCKS_EXCLUDED(mu_);
  // Runs `then` once every step and batch accepted under `client_key` is durable: at once (on
  // this thread) when they are, else from the store's thread after their commit, with the
  // commit's status (or the error of the client's last step's learning).
  void WhenDurable(absl::string_view client_key, std::function<void(absl::Status)> then);
  // Learns a batch and appends it to the log. `on_durable(status, stored)` runs (on the store's
  // thread or, for a batch already durable, on this one) when the batch is committed, with the
  // number of transitions it stored (0 for a resent batch). Errors returned here are about the
  // request; nothing of the batch is learned or stored then. `stream` as for Control.
  // A batch numbered `sequence`; errors name the request's fields ("transitions[3].state").
  absl::Status Ingest(absl::string_view client_key, uint64_t sequence,
                      std::vector<Transition> transitions,
                      std::function<void(absl::Status, uint64_t stored)> on_durable,
                      uint64_t stream = 0);
  // The reads below make a pending step first, like every call (hence not const).
  // The agent's choice in `state` and its Q values, learning nothing.
  absl::StatusOr<ActAnswer> Act(absl::Span<const double> state, bool explore);
  // The model's forward answer for each query (at most 10000).
  absl::StatusOr<std::vector<ForwardAnswer>> Predict(absl::Span<const PredictQuery> queries);
  // The lead-in state of `target` under each action, by action index.
  absl::StatusOr<std::vector<LeadInAnswer>> LeadIn(absl::Span<const double> target);
  SessionStats Stats();
  // What the memory holds, oldest first: each stored transition's [state, action's input] and
  // [next_state, reward] as its forward memory keeps them (to compare two memories).
  std::vector<std::pair<std::vector<double>, std::vector<double>>> MemorySamples();
  // The estimated bytes of the session's memory (its samples and their trees) and of its agent's
  // weights, as of its latest learning, and whether its memory is full (at its capacity it
  // grows no more): for the daemon's memory budget, read without the lock.
  uint64_t estimated_bytes() const { return estimated_bytes_.load(); }
  bool memory_full() const { return memory_full_.load(); }
  // From now on the session keeps its estimated_bytes counted in `total` (its estimate is added
  // at once, and each change of it as it learns), and no longer in the total it counted into
  // before, which loses its estimate; nullptr: counted in none. Lets a daemon hold the sum over
  // its sessions without visiting each.
  void CountInto(std::shared_ptr<std::atomic<uint64_t>> total) ABSL_LOCKS_EXCLUDED(tally_mu_);
  // The bytes of the agent's weights (0 without an agent), which TakeCut encodes into a string
  // of about their size: what a checkpoint or snapshot of the session holds besides it.
  uint64_t weight_bytes() const { return weight_bytes_; }
  // The state dimensions' names ("" for one without), as the options give them.
  const std::vector<std::string>& state_names() const { return state_names_; }
  // A client's numbering: the highest step or batch accepted under `client_key`, and the
  // highest committed (0 and 0 for a key never seen).
  struct Numbering {
    uint64_t last = 0;
    uint64_t durable = 0;
  };
  Numbering ClientNumbering(absl::string_view client_key);

  // Forgets the clients last seen before `seen_before` that no stream holds and whose every
  // step and batch is durable: `forget` (which deletes their watermarks from the store) runs
  // first, with the session's calls held, and only if it succeeds are they forgotten here. A
  // client that comes back afterwards numbers from scratch. Returns how many were forgotten.
  absl::StatusOr<size_t> ExpireClients(
      absl::Time seen_before,
      absl::FunctionRef<absl::Status(const std::vector<std::string>& keys)> forget);

  // The agent's learned state (empty for a model-only session) and the number of transitions the
  // session had learned from when it was taken: a consistent cut of memory and agent, since the
  // log holds the transitions in the order they were learned.
  struct Cut {
    std::string agent_state;
    int64_t log_size = 0;
    // Stats' steps, episodes and ingested, and each client's numbering (by client key), as of
    // the cut.
    int64_t steps = 0;
    int64_t episodes = 0;
    int64_t ingested = 0;
    ClientWatermarks watermarks;
    // For a checkpoint of a session whose memory has a capacity: the log's start that keeps
    // every row the memory holds (Store::PutCheckpoint's trim); none when the whole log is
    // needed (no capacity, or a learning whose repeats could not be told apart).
    std::optional<LogStart> trim;
  };
  // `for_checkpoint`: the cut goes to the session's checkpoint, which is then no longer due.
  // A snapshot's or an export's cut leaves it due (they copy the agent elsewhere).
  absl::StatusOr<Cut> TakeCut(bool for_checkpoint);
  // True when something was learned since the last checkpoint's TakeCut (a checkpoint is due).
  bool dirty() const { return dirty_.load(); }
  // Marks a checkpoint due again, after one that failed to be stored.
  void set_dirty() { dirty_ = true; }
  void set_last_checkpoint(int64_t unix_micros) { last_checkpoint_ = unix_micros; }

  // Ends the plan in progress at its next model transition, and every later step plans nothing:
  // for the daemon's shutdown, which then waits no longer than a model transition for learning.
  void StopPlanning() { stop_planning_ = true; }

  // After Close every call answers NOT_FOUND (the session was deleted or replaced), so that
  // streams still holding it stop. An answered step whose learning is still pending is dropped:
  // nothing is appended to the store for a closed session.
  void Close();
  // Closed by Close or CloseReplacing (deleted, replaced or reloaded).
  bool closed() const;
  // Runs `replace` (which replaces the session's stored content, e.g. with a snapshot's) with
  // the session quiet: its pending step learned and appended first, and no call of the session
  // running until `replace` returns, so no step can land in the replaced log after the store's
  // last drain. Closes the session when `replace` succeeds, every call answering `closed_as`
  // from then on (NOT_FOUND as after Close when OK); otherwise it stays open and unchanged.
  // NOT_FOUND when already closed.
  absl::Status CloseReplacing(absl::FunctionRef<absl::Status()> replace,
                              absl::Status closed_as = absl::OkStatus());
  // The first append of the session that failed to commit (OK if none): the session refuses to
  // learn until it is reloaded.
  absl::Status store_fault() const;

 private:
  struct Client {
    explicit Client(absl::string_view client_key) : key(client_key) {}
    const std::string key;
    uint64_t last = 0;                 // highest step / batch accepted
    int last_action = -1;              // answered for step `last` (-1: none, or it ended)
    std::vector<double> last_state;    // of step `last`: the episode's state while in_episode
    std::atomic<uint64_t> durable{0};  // highest committed
    TdAgent::Episode episode;
    bool in_episode = false;
    // The answered step whose learning is pending: its transition (none for an episode's
    // start), its number, and the microseconds its answer took.
    std::vector<Transition> pending_rows;
    uint64_t pending_step = 0;
    double pending_us = 0.0;
    // Made for this client and not yet in an answer.
    uint64_t unreported_updates = 0;
    uint64_t unreported_discarded = 0;
    // The error of a pending step's learning, for the client's next call.
    absl::Status error;
    absl::Time last_seen;  // by a call of the client (GetClient), for ExpireClients
  };

  Session(const SessionRecord& record, std::vector<std::string> state_names,
          std::unique_ptr<RemoteTask> task, std::unique_ptr<TdAgent> agent,
          std::unique_ptr<LearnedModel> own_model, Store* store);
  absl::Status CheckOpen() const ABSL_SHARED_LOCKS_REQUIRED(mu_);
  // CheckOpen, and no append of the session failed (see the file comment).
  absl::Status CheckWritable() const ABSL_SHARED_LOCKS_REQUIRED(mu_);
  // Control's parts: the request's own checks (before any lock), the answer to a resent step
  // (already learned and stored), and the agent's part of a new one: the action answered (-1
  // when the episode ends), the transition to learn added to `rows`.
  absl::Status CheckStep(const ControlStep& request) const;
  absl::Status AnswerResent(const Client& client, const ControlStep& request, ControlAnswer* answer)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<int> TakeStep(Client* client, const ControlStep& request,
                               std::vector<Transition>* rows) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status CheckState(absl::Span<const double> state, absl::string_view field) const;
  absl::Status CheckAction(int action, absl::string_view field) const;
  std::shared_ptr<Client> GetClient(absl::string_view key) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The client of a call on `stream` (see Attach): ABORTED if another stream took it over.
  absl::StatusOr<std::shared_ptr<Client>> StreamClient(absl::string_view key, uint64_t stream)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Makes the pending step's learning (the client's episode, the model, the log); without its
  // planning when `caller` (the client key of the Control or Ingest that makes it) is another.
  void LearnPendingLocked(absl::string_view caller = {}) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The agent's say between two model transitions (TdAgent::set_planning_proceed), with mu_ held
  // by the call that plans: gives mu_ up while the reads that arrived take it (yielding_ keeps
  // the calls that change the session out meanwhile); false once planning is to stop.
  bool BetweenPlans() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The condition of the calls that change the session (they lock mu_ with it).
  bool NotYielding() const ABSL_SHARED_LOCKS_REQUIRED(mu_) { return !yielding_; }
  // A read announces itself before it locks mu_ and counts itself in once it holds it, with
  // nothing that can wait or return in between.
  void ArriveRead() const { reads_arrived_.fetch_add(1); }
  void EnterRead() const { reads_entered_.fetch_add(1); }
  // A Control or Ingest announces its client key likewise, so that another client's plan ends
  // (see the top); EnterWrite holds mu_.
  void ArriveWrite(absl::string_view key) ABSL_LOCKS_EXCLUDED(mu_, writers_mu_);
  void EnterWrite(absl::string_view key) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_)
      ABSL_LOCKS_EXCLUDED(writers_mu_);
  // Whether the plan for planning_for_ is to end for another client's step or batch.
  bool PlanCut() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) ABSL_LOCKS_EXCLUDED(writers_mu_);
  // Sets estimated_bytes_ and memory_full_ from the memory's size.
  void Estimate() ABSL_SHARED_LOCKS_REQUIRED(mu_);
  // Adds the agent's model updates and discarded answers since `before` to the client's.
  void Count(Client& client, const AgentCounters& before) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Compaction's bookkeeping after `n` transitions from log index `first` were learned, the
  // model having counted `repeats_before` repeats before them (see stored_at_).
  void Track(int64_t first, size_t n, int64_t repeats_before) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // A real transition not taken by the agent itself goes to the session's own model.
  absl::Status ObserveOwn(const Transition& t) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Appends rows under the client's number; the watermark and log size follow the commit.
  void Append(const std::shared_ptr<Client>& client, absl::string_view key, uint64_t seq,
              std::vector<Transition> rows, std::function<void(absl::Status)> then)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Learns a new batch (numbered `sequence`) and appends it under the client's number.
  absl::Status LearnBatch(const std::shared_ptr<Client>& client, absl::string_view client_key,
                          uint64_t sequence, std::vector<Transition> rows,
                          std::function<void(absl::Status, uint64_t)> on_durable)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  int64_t id_;  // set once more by Adopt, before the session is shared
  const std::string name_;
  int64_t created_unix_micros_;
  std::string request_id_;  // set once more by Adopt, like id_
  const std::string options_;
  const std::vector<std::string> state_names_;
  const std::unique_ptr<const RemoteTask> task_;
  Store* const store_;

  mutable absl::Mutex mu_;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status closed_as_ ABSL_GUARDED_BY(mu_);  // what calls answer once closed; OK: NOT_FOUND
  std::unique_ptr<TdAgent> agent_ ABSL_GUARDED_BY(mu_);           // null: model only
  std::unique_ptr<LearnedModel> own_model_ ABSL_GUARDED_BY(mu_);  // when the agent has none
  LearnedModel* model_;  // own_model_ or the agent's; mutated under mu_ exclusively
  absl::flat_hash_map<std::string, std::shared_ptr<Client>> clients_ ABSL_GUARDED_BY(mu_);
  // The client whose last step's learning is pending (at most one: every call makes it first).
  std::shared_ptr<Client> pending_ ABSL_GUARDED_BY(mu_);
  // The stream that holds each client key (Attach). A lock of its own, after mu_ and never
  // held while waiting: a stream lets its client go from the store's thread, which mu_'s
  // holder may be waiting for.
  mutable absl::Mutex streams_mu_ ABSL_ACQUIRED_AFTER(mu_);
  absl::flat_hash_map<std::string, uint64_t> streams_ ABSL_GUARDED_BY(streams_mu_);
  std::atomic<bool> has_pending_{false};            // pending_ != nullptr, read without the lock
  bool yielding_ ABSL_GUARDED_BY(mu_) = false;      // a plan gave mu_ up to reads (BetweenPlans)
  mutable std::atomic<uint64_t> reads_arrived_{0};  // see ArriveRead
  mutable std::atomic<uint64_t> reads_entered_{0};
  // The client keys of the Control and Ingest calls waiting for mu_ (see ArriveWrite), counted
  // also in writers_waiting_ to be read without the lock. After mu_, never held while waiting.
  mutable absl::Mutex writers_mu_ ABSL_ACQUIRED_AFTER(mu_);
  absl::flat_hash_map<std::string, int> waiting_writers_ ABSL_GUARDED_BY(writers_mu_);
  std::atomic<int> writers_waiting_{0};
  std::string planning_for_ ABSL_GUARDED_BY(mu_);  // the client key whose learning plans now
  bool plan_cut_ ABSL_GUARDED_BY(mu_) = false;     // that learning runs on another's call
  std::atomic<bool> stop_planning_{false};
  std::vector<double> values_ ABSL_GUARDED_BY(mu_);  // Act's scratch

  uint64_t steps_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t episodes_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t ingested_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t learned_ ABSL_GUARDED_BY(mu_) = 0;  // transitions learned = appended to the log
  // Compaction's bookkeeping, for a memory with a capacity: the log index of each transition
  // the memory holds, oldest first, and the ascending log indices of the transitions that were
  // exact repeats (not stored), from the log's start on. `tracked_` turns false for good when a
  // learning of several transitions counted some of them as repeats (which ones is unknown).
  std::deque<int64_t> stored_at_ ABSL_GUARDED_BY(mu_);
  std::deque<int64_t> repeated_ ABSL_GUARDED_BY(mu_);
  bool tracked_ ABSL_GUARDED_BY(mu_) = true;
  double step_us_sum_ ABSL_GUARDED_BY(mu_) = 0;
  double step_us_max_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t timed_steps_ ABSL_GUARDED_BY(mu_) = 0;
  // Raised by the store's commit callbacks, which may outlive a deleted session.
  std::shared_ptr<std::atomic<int64_t>> durable_log_size_;
  // The first failed append, set by the store's callbacks likewise.
  struct StoreFault {
    absl::Mutex mu;
    absl::Status status ABSL_GUARDED_BY(mu);
  };
  std::shared_ptr<StoreFault> fault_;
  std::atomic<bool> dirty_{false};
  std::atomic<int64_t> last_checkpoint_{0};
  uint64_t weight_bytes_ = 0;  // of the agent's value function, set by the constructor
  // A leaf: held only to change estimated_bytes_ and the total it is counted in together.
  absl::Mutex tally_mu_ ABSL_ACQUIRED_AFTER(mu_);
  std::atomic<uint64_t> estimated_bytes_{0};
  std::shared_ptr<std::atomic<uint64_t>> tally_ ABSL_GUARDED_BY(tally_mu_);  // see CountInto
  std::atomic<bool> memory_full_{false};
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_SESSION_H_
