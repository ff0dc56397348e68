#include "server/service/dynamem_service.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <deque>
#include <iterator>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/functional/any_invocable.h"
#include "absl/functional/function_ref.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "dynamem/v1/version.h"
#include "proto/convert/admin.h"
#include "proto/convert/chunk_checksum.h"
#include "proto/convert/options.h"
#include "proto/convert/predictions.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/session_metadata.h"
#include "proto/convert/stored_options.h"
#include "proto/convert/transitions.h"
#include "proto/dynamem/v1/backup_checksum.h"
#include "server/service/grpc_status.h"
#include "server/service/replica_record.h"
#include "server/service/session_stream.h"
#include "server/service/tsan_handoff.h"
#include "server/store/backup.h"
#include "xxhash.h"

namespace dynamem::server {
namespace {

// A unary call, counted in flight until gRPC is done with it.
class UnaryReactor final : public TsanHandOff<grpc::ServerUnaryReactor> {
 public:
  explicit UnaryReactor(DynamemService* service) : in_flight_(service) {}
  void OnDone() override {
    JoinReactions();
    delete this;
  }

 private:
  DynamemService::InFlight in_flight_;
};

// A call whose dynamem-session metadata names another session than its request does (a proxy
// routes on the metadata, so such a call may have reached the wrong daemon).
absl::Status CheckRouted(const grpc::CallbackServerContext& context, const std::string& name,
                         absl::string_view field) {
  if (name.empty()) return absl::OkStatus();
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find(kSessionMetadataKey);
  if (it == metadata.end() || absl::string_view(it->second.data(), it->second.size()) == name) {
    return absl::OkStatus();
  }
  return WithField(WithReason(absl::InvalidArgumentError(absl::StrCat(
                                  "the request concerns session '", name, "' but its metadata ",
                                  kSessionMetadataKey, " names '",
                                  absl::string_view(it->second.data(), it->second.size()), "'")),
                              reason::kSessionMetadataMismatch),
                   field);
}

// CheckRouted, then whether this replica serves `method` on the session `request` names, by
// name or by id (DynamemService::CheckServed): the checks of the session a call gives.
template <typename Request>
auto IdRefOf(const Request& request)
    -> decltype(request.session(), static_cast<const v1::SessionRef*>(nullptr)) {
  return request.session().ref_case() == v1::SessionRef::kId ? &request.session() : nullptr;
}
const v1::SessionRef* IdRefOf(const v1::RestoreSnapshotRequest& request) {
  return request.has_replace() && request.replace().ref_case() == v1::SessionRef::kId
             ? &request.replace()
             : nullptr;
}
const v1::SessionRef* IdRefOf(const google::protobuf::Message&) { return nullptr; }

template <typename Request>
absl::Status CheckRoutedAndServed(DynamemService& service,
                                  const grpc::CallbackServerContext& context, Method method,
                                  const Request& request) {
  const std::string name = SessionNameOf(request);
  if (absl::Status s = CheckRouted(context, name, SessionFieldOf(request)); !s.ok()) return s;
  if (const v1::SessionRef* id = IdRefOf(request); id != nullptr) {
    // A session named by id is checked by its name (an unknown id is the handler's NOT_FOUND),
    // so that a session being moved cannot be changed by naming its id instead.
    absl::StatusOr<std::shared_ptr<Session>> session = service.manager().Find(FromProto(*id));
    return session.ok() ? service.CheckServed(method, (*session)->name()) : absl::OkStatus();
  }
  return service.CheckServed(method, name);
}

// A unary call's status: `handler`'s once the call is admitted. A call that begins while the
// sessions load or after SIGTERM is refused: the server may cancel it any moment, even once it
// took effect. (It is counted in flight before the check, so the drain waits for the calls that
// passed it.) The caller is authorized for `access` first (DynamemService::Authorize) and
// handed to `handler`; a call whose metadata names another session, or a session this replica
// does not serve, is refused (CheckRoutedAndServed).
template <typename Request>
absl::Status RunUnary(DynamemService* service, const grpc::CallbackServerContext& context,
                      const Request& request, const DynamemService::Access& access,
                      absl::FunctionRef<absl::Status(const Caller&)> handler) {
  const absl::Status available = service->Availability();
  absl::StatusOr<Caller> caller =
      available.ok() ? service->Authorize(context, access) : absl::StatusOr<Caller>(available);
  const absl::Status status = caller.ok()
                                  ? CheckRoutedAndServed(*service, context, access.method, request)
                                  : caller.status();
  return status.ok() ? handler(*caller) : status;
}

// Runs the call (RunUnary) on the callback thread and finishes it with its status: for the
// calls that only read what is in memory.
template <typename Request>
grpc::ServerUnaryReactor* Unary(DynamemService* service, grpc::CallbackServerContext* context,
                                const Request& request, const DynamemService::Access& access,
                                absl::FunctionRef<absl::Status(const Caller&)> handler) {
  UnaryReactor* reactor = new UnaryReactor(service);
  reactor->Finish(ToGrpcStatus(RunUnary(service, *context, request, access, handler)));
  return reactor;
}

// As Unary, on the service's call threads (DynamemService::call_queue): for the calls that
// write the store or compute for long, which on the callback thread would hold up the streams
// it serves. `handler` runs later: it holds copies, not references, of what it uses (the
// context, request and response live until the call finishes).
template <typename Request>
grpc::ServerUnaryReactor* OffloadedUnary(
    DynamemService* service, grpc::CallbackServerContext* context, const Request* request,
    DynamemService::Access access, absl::AnyInvocable<absl::Status(const Caller&) const> handler) {
  UnaryReactor* reactor = new UnaryReactor(service);
  service->call_queue().Post([service, context, request, access = std::move(access),
                              handler = std::move(handler), reactor]() mutable {
    reactor->Finish(ToGrpcStatus(RunUnary(service, *context, *request, access, handler)));
  });
  return reactor;
}

// The session that `request` names, for `handler`.
template <typename Request>
absl::Status OnSession(DynamemService* service, const Request& request,
                       absl::FunctionRef<absl::Status(Session&)> handler) {
  absl::StatusOr<std::shared_ptr<Session>> session =
      service->manager().Find(FromProto(request.session()));
  if (!session.ok()) return session.status();
  return handler(**session);
}

// Unary `method` on the session that `request` names: `handler` runs with it once the caller
// is authorized for it and it is found.
template <typename Request>
grpc::ServerUnaryReactor* UnaryOnSession(DynamemService* service,
                                         grpc::CallbackServerContext* context,
                                         const Request& request, Method method,
                                         absl::FunctionRef<absl::Status(Session&)> handler) {
  return Unary(service, context, request, {method, {request.session()}, ""},
               [&](const Caller&) { return OnSession(service, request, handler); });
}

// As UnaryOnSession, on the service's call threads (OffloadedUnary).
template <typename Request>
grpc::ServerUnaryReactor* OffloadedUnaryOnSession(
    DynamemService* service, grpc::CallbackServerContext* context, const Request* request,
    Method method, absl::AnyInvocable<absl::Status(Session&) const> handler) {
  return OffloadedUnary(service, context, request, {method, {request->session()}, ""},
                        [service, request, handler = std::move(handler)](const Caller&) {
                          return OnSession(service, *request, handler);
                        });
}

const std::string& Name(const SnapshotInfo& snapshot) { return snapshot.name; }

// An entry of ListSessions: a served session, or (session null) a quarantined one, listed so
// that an operator sees it.
struct ListedSession {
  std::shared_ptr<Session> session;
  QuarantinedSession quarantined;
};
const std::string& Name(const ListedSession& s) {
  return s.session != nullptr ? s.session->name() : s.quarantined.name;
}
absl::Status ListingToProto(const ListedSession& s, v1::Session* out) {
  if (s.session != nullptr) return ToProto(s.session->info(), out);
  ToProto(s.quarantined, out);
  return absl::OkStatus();
}
// The sessions, served and quarantined, that `caller` may read, in name order.
std::vector<ListedSession> Readable(const Caller& caller, const SessionManager& manager) {
  std::vector<ListedSession> readable;
  for (std::shared_ptr<Session>& s : manager.List()) {
    if (caller.May(Role::kRead, s->name())) readable.push_back({std::move(s), {}});
  }
  for (QuarantinedSession& q : manager.Quarantined()) {
    if (caller.May(Role::kRead, q.name)) readable.push_back({nullptr, std::move(q)});
  }
  std::sort(readable.begin(), readable.end(),
            [](const ListedSession& a, const ListedSession& b) { return Name(a) < Name(b); });
  return readable;
}

// A page token: the last name of the previous page, then 8 bytes of XXH3 over the list's kind
// and that name, in web-safe base64. Opaque to clients; it stays valid across restarts, and one
// the daemon did not give (or gave for the other list) fails the tag.
std::string PageToken(absl::string_view list, absl::string_view name) {
  const uint64_t tag =
      XXH3_64bits_withSeed(name.data(), name.size(), XXH3_64bits(list.data(), list.size()));
  std::string raw(name);
  for (int i = 0; i < 8; ++i) raw.push_back(static_cast<char>(tag >> (8 * i)));
  return absl::WebSafeBase64Escape(raw);
}

// The name a page token of `list` holds ("" for the empty token, the first page).
absl::StatusOr<std::string> PageTokenName(absl::string_view list, const std::string& token) {
  if (token.empty()) return std::string();
  std::string raw;
  // A token holds a name (at most 128 bytes) and its tag in base64.
  if (token.size() <= 256 && absl::WebSafeBase64Unescape(token, &raw) && raw.size() > 8) {
    const std::string name = raw.substr(0, raw.size() - 8);
    if (PageToken(list, name) == token) return name;
  }
  return InvalidField("page_token", "is not a token this daemon gave");
}

// A page of `items` (sorted by name) after `page_token`: what a List call of `list` answers.
template <typename Item, typename Add>
absl::Status Page(absl::string_view list, const std::vector<Item>& items, uint32_t page_size,
                  const std::string& page_token, std::string* next_page_token, Add add) {
  constexpr uint32_t kDefaultPageSize = 100, kMaxPageSize = 1000;
  const uint32_t size = page_size == 0 ? kDefaultPageSize : std::min(page_size, kMaxPageSize);
  absl::StatusOr<std::string> after = PageTokenName(list, page_token);
  if (!after.ok()) return after.status();
  auto it =
      std::upper_bound(items.begin(), items.end(), *after,
                       [](const std::string& name, const Item& item) { return name < Name(item); });
  for (uint32_t n = 0; it != items.end() && n < size; ++it, ++n) add(*it);
  if (it != items.end()) *next_page_token = PageToken(list, Name(*std::prev(it)));
  return absl::OkStatus();
}

v1::SessionRef Named(const std::string& name) {
  v1::SessionRef ref;
  ref.set_name(name);
  return ref;
}

// The session a restore creates or replaces.
v1::SessionRef RestoreTarget(const v1::RestoreSnapshotRequest& request) {
  return request.has_replace() ? request.replace() : Named(request.new_session());
}

absl::Status Denied(Method method, absl::string_view session) {
  const absl::string_view role = RoleName(RequiredRole(method));
  return WithReason(absl::PermissionDeniedError(
                        session.empty() ? absl::StrCat(MethodName(method), " needs the role '",
                                                       role, "', which the token has on no session")
                                        : absl::StrCat(MethodName(method), " needs the role '",
                                                       role, "' on session '", session,
                                                       "', which the token does not have there")),
                    reason::kRoleRequired);
}

// Finishes a stream that begins while the sessions load or after SIGTERM before it does
// anything (see Unary); true if so.
template <typename Reactor>
bool RefusedUnavailable(const DynamemService& service, Reactor* reactor) {
  absl::Status available = service.Availability();
  if (available.ok()) return false;
  reactor->Finish(ToGrpcStatus(available));
  return true;
}

// Finishes a stream that found no free StreamSlot before it reads anything; true if so.
template <typename Reactor>
bool RefusedOverLimit(const DynamemService::StreamSlot& slot, Reactor* reactor) {
  if (slot.status().ok()) return false;
  reactor->Finish(ToGrpcStatus(slot.status()));
  return true;
}

// Finishes a stream whose caller `access` refuses (DynamemService::Authorize) before it reads
// anything; true if so.
template <typename Reactor>
bool RefusedCaller(DynamemService& service, const grpc::CallbackServerContext& context,
                   const DynamemService::Access& access, Reactor* reactor) {
  absl::StatusOr<Caller> caller = service.Authorize(context, access);
  if (caller.ok()) return false;
  reactor->Finish(ToGrpcStatus(caller.status()));
  return true;
}

// The stream's client id, prefixed by the stream kind so that a robot may use one id for its
// Control loop and its Ingest batches (their numbers are separate sequences).
absl::StatusOr<std::string> ClientKey(absl::string_view prefix, const std::string& client_id) {
  if (absl::Status s = CheckName(client_id, "client_id"); !s.ok()) return s;
  return absl::StrCat(prefix, client_id);
}

// Whether `ref` names `session` (by name or id), whether or not it is still registered.
bool Names(const v1::SessionRef& ref, const Session& session) {
  switch (ref.ref_case()) {
    case v1::SessionRef::kName:
      return ref.name() == session.name();
    case v1::SessionRef::kId:
      return ref.id() == static_cast<uint64_t>(session.id());
    default:
      return false;
  }
}

// One observation in, one answer out, strictly alternating: the robot's loop. The answer goes
// out before the step is learned (Session::Control); once it is written the learning goes to the
// WorkQueue, to run while the robot applies the action (a next observation that comes sooner
// has the session make it first). When the client half-closes, the stream finishes once every step
// it sent is durable, so an OK status tells the robot that nothing it sent can be lost.
class ControlReactor final
    : public TsanHandOff<grpc::ServerBidiReactor<v1::ControlRequest, v1::ControlResponse>> {
 public:
  ControlReactor(DynamemService* service, grpc::CallbackServerContext* context)
      : service_(service),
        context_(context),
        in_flight_(service),
        slot_(service),
        stream_(service->NextStreamId()) {
    // A token that may not call Control anywhere is refused before the first message.
    if (RefusedUnavailable(*service_, this) || RefusedOverLimit(slot_, this) ||
        RefusedCaller(*service_, *context_, {Method::kControl, {}, ""}, this)) {
      return;
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    const Reaction reaction(this, Channel::kRead);
    if (!ok) {  // the client closed its side
      if (session_ == nullptr) return End(grpc::Status::OK);
      return session_->WhenDurable(key_, [this](absl::Status s) { End(ToGrpcStatus(s)); });
    }
    if (absl::Status s = service_->Availability(); !s.ok()) return End(ToGrpcStatus(s));
    if (session_ == nullptr) {
      if (absl::StatusOr<Caller> c =
              service_->Authorize(*context_, {Method::kControl, {request_.session()}, ""});
          !c.ok()) {
        return End(ToGrpcStatus(c.status()));
      }
      if (absl::Status s = CheckRoutedAndServed(*service_, *context_, Method::kControl, request_);
          !s.ok()) {
        return End(ToGrpcStatus(s));
      }
      absl::StatusOr<std::shared_ptr<Session>> session =
          service_->manager().Find(FromProto(request_.session()));
      if (!session.ok()) return End(ToGrpcStatus(session.status()));
      absl::StatusOr<std::string> key = ClientKey("c:", request_.client_id());
      if (!key.ok()) return End(ToGrpcStatus(key.status()));
      if (absl::Status s = (*session)->Attach(*key, stream_, request_.take_over()); !s.ok()) {
        return End(ToGrpcStatus(s));
      }
      session_ = *std::move(session);
      key_ = *std::move(key);
    }
    if (absl::Status s = service_->manager().CheckMemoryBudget(*session_); !s.ok()) {
      return End(ToGrpcStatus(s));
    }
    // On every step (a session named by id is checked here first): a session this replica
    // stops owning is being moved (SetReplica).
    if (absl::Status s = service_->CheckServed(Method::kControl, session_->name()); !s.ok()) {
      return End(ToGrpcStatus(s));
    }
    ControlAnswer answer;
    if (absl::Status s = session_->Control(key_, FromProto(request_), &answer, stream_); !s.ok()) {
      return End(ToGrpcStatus(s));
    }
    response_.Clear();
    ToProto(answer, &response_);
    StartWrite(&response_);
  }
  void OnWriteDone(bool ok) override {
    const Reaction reaction(this, Channel::kWrite);
    // Learned whether or not the answer arrived: the step was taken. The closure holds the
    // session, not this reactor, which may be gone by the time it runs.
    service_->learning_queue().Post([session = session_] { session->LearnPending(); });
    if (!ok) return End(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    StartRead(&request_);
  }
  void OnDone() override {
    JoinReactions();
    if (session_ != nullptr) session_->Detach(key_, stream_);  // a cancelled stream
    delete this;
  }

 private:
  // Lets the client id go before the client can see the stream end: its next stream may come
  // at once.
  void End(const grpc::Status& status) {
    if (session_ != nullptr) session_->Detach(key_, stream_);
    Finish(status);
  }
  DynamemService* const service_;
  grpc::CallbackServerContext* const context_;
  DynamemService::InFlight in_flight_;
  const DynamemService::StreamSlot slot_;
  const uint64_t stream_;
  std::shared_ptr<Session> session_;
  std::string key_;  // of the client the stream drives, set with session_
  v1::ControlRequest request_;
  v1::ControlResponse response_;
};

// Batches are read on while earlier ones commit; each is acknowledged from the store's commit
// callback. The stream finishes once the client is done and every batch is acknowledged, so no
// callback can outlive the reactor.
class IngestReactor final
    : public TsanHandOff<grpc::ServerBidiReactor<v1::IngestRequest, v1::IngestResponse>> {
 public:
  IngestReactor(DynamemService* service, grpc::CallbackServerContext* context)
      : service_(service),
        context_(context),
        in_flight_(service),
        slot_(service),
        stream_(service->NextStreamId()) {
    if (RefusedUnavailable(*service_, this) || RefusedOverLimit(slot_, this) ||
        RefusedCaller(*service_, *context_, {Method::kIngest, {}, ""}, this)) {
      return;
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    const Reaction reaction(this, Channel::kRead);
    if (!ok) return StopReading(absl::OkStatus());
    if (absl::Status s = service_->Availability(); !s.ok()) return StopReading(s);
    if (session_ == nullptr) {
      if (absl::StatusOr<Caller> c =
              service_->Authorize(*context_, {Method::kIngest, {request_.session()}, ""});
          !c.ok()) {
        return StopReading(c.status());
      }
      if (absl::Status s = CheckRoutedAndServed(*service_, *context_, Method::kIngest, request_);
          !s.ok()) {
        return StopReading(s);
      }
      absl::StatusOr<std::shared_ptr<Session>> session =
          service_->manager().Find(FromProto(request_.session()));
      if (!session.ok()) return StopReading(session.status());
      session_ = *std::move(session);
    } else if (!Names(request_.session(), *session_)) {
      // An unset or unknown ref fails as in a first batch; another session is a switch.
      absl::StatusOr<std::shared_ptr<Session>> other =
          service_->manager().Find(FromProto(request_.session()));
      if (!other.ok()) return StopReading(other.status());
      return StopReading(absl::InvalidArgumentError(
          "session: a stream feeds the session of its first batch only"));
    }  // else: the stream's session, or NOT_FOUND from it once deleted or replaced
    absl::StatusOr<std::string> key = ClientKey("i:", request_.client_id());
    if (!key.ok()) return StopReading(key.status());
    if (key_.empty()) {
      if (absl::Status s = session_->Attach(*key, stream_, request_.take_over()); !s.ok()) {
        return StopReading(s);
      }
      key_ = *key;
    } else if (*key != key_) {
      return StopReading(InvalidField(
          "client_id", absl::StrCat("must stay '", key_.substr(2),
                                    "', the stream's first (one stream feeds one client)")));
    }
    if (absl::Status s = service_->manager().CheckMemoryBudget(*session_); !s.ok()) {
      return StopReading(s);
    }
    // On every batch, as for Control.
    if (absl::Status s = service_->CheckServed(Method::kIngest, session_->name()); !s.ok()) {
      return StopReading(s);
    }
    {
      absl::MutexLock lock(&mu_);
      ++pending_;
    }
    const uint64_t sequence = request_.sequence();
    absl::Status s = session_->Ingest(
        *key, sequence, FromProto(request_.transitions()),
        [this, sequence](absl::Status status, uint64_t stored) {
          OnDurable(sequence, std::move(status), stored);
        },
        stream_);
    if (!s.ok()) {
      {
        absl::MutexLock lock(&mu_);
        --pending_;
      }
      return StopReading(Prefixed(absl::StrCat("batch ", sequence, ": "), s));
    }
    {
      // Read-ahead bounded: past kReadAhead batches not yet committed, the next read waits for
      // a commit (OnDurable), so a slow disk slows the client instead of filling memory.
      absl::MutexLock lock(&mu_);
      if (pending_ >= kReadAhead) {
        read_paused_ = true;
        return;
      }
    }
    StartRead(&request_);
  }

  void OnWriteDone(bool ok) override {
    const Reaction reaction(this, Channel::kWrite);
    std::optional<grpc::Status> done;
    {
      absl::MutexLock lock(&mu_);
      writing_ = false;
      if (!ok && error_.ok()) error_ = absl::CancelledError("the client went away");
      if (!ok) queue_.clear();
      done = Progress();
    }
    if (done) End(*std::move(done));
  }
  void OnDone() override {
    JoinReactions();
    if (!key_.empty()) session_->Detach(key_, stream_);  // a cancelled stream
    delete this;
  }

 private:
  // As ControlReactor::End. Called without mu_ (see Progress).
  void End(const grpc::Status& status) {
    if (!key_.empty()) session_->Detach(key_, stream_);
    Finish(status);
  }
  void OnDurable(uint64_t sequence, absl::Status status, uint64_t stored) {
    std::optional<grpc::Status> done;
    bool resume = false;
    {
      absl::MutexLock lock(&mu_);
      --pending_;
      resume = std::exchange(read_paused_, false);
      if (!status.ok()) {
        if (error_.ok()) {
          error_ = Prefixed(absl::StrCat("batch ", sequence, " not committed: "), status);
        }
      } else if (error_.ok()) {
        v1::IngestResponse ack;
        ack.set_durable_sequence(sequence);
        ack.set_stored(stored);
        queue_.push_back(std::move(ack));
      }
      done = Progress();
    }
    // The read outstanding keeps the stream from finishing: done is empty while it waits.
    if (resume) StartRead(&request_);
    if (done) End(*std::move(done));
  }
  void StopReading(absl::Status status) {
    std::optional<grpc::Status> done;
    {
      absl::MutexLock lock(&mu_);
      reads_done_ = true;
      if (!status.ok() && error_.ok()) error_ = std::move(status);
      done = Progress();
    }
    if (done) End(*std::move(done));
  }
  // Starts the next write; or, when nothing is left to do, returns the status to finish with,
  // which the caller passes to Finish once it has released mu_: OnDone may run at once on another
  // thread and delete the reactor, its mutex with it.
  std::optional<grpc::Status> Progress() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_ || writing_) return std::nullopt;
    if (!queue_.empty()) {
      writing_ = true;
      current_ = std::move(queue_.front());
      queue_.pop_front();
      StartWrite(&current_);
      return std::nullopt;
    }
    if (reads_done_ && pending_ == 0) {
      finished_ = true;
      return ToGrpcStatus(error_);
    }
    return std::nullopt;
  }

  DynamemService* const service_;
  grpc::CallbackServerContext* const context_;
  DynamemService::InFlight in_flight_;
  const DynamemService::StreamSlot slot_;
  const uint64_t stream_;
  std::shared_ptr<Session> session_;  // set by the first batch, read thread only
  std::string key_;                   // the client the stream feeds, attached with its first batch
  v1::IngestRequest request_;
  absl::Mutex mu_;
  std::deque<v1::IngestResponse> queue_ ABSL_GUARDED_BY(mu_);
  v1::IngestResponse current_ ABSL_GUARDED_BY(mu_);
  // Batches read ahead of their commit at most, per stream.
  static constexpr int kReadAhead = 16;
  int pending_ ABSL_GUARDED_BY(mu_) = 0;           // batches learned, not yet committed
  bool read_paused_ ABSL_GUARDED_BY(mu_) = false;  // kReadAhead reached: OnDurable reads on
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool reads_done_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status error_ ABSL_GUARDED_BY(mu_);
};

// The session's chunks one write at a time (ExportStream): the log is read from the store a
// batch at a time as the client takes them, so a slow client holds one batch.
class ExportReactor final : public TsanHandOff<grpc::ServerWriteReactor<v1::SessionChunk>> {
 public:
  ExportReactor(DynamemService* service, grpc::CallbackServerContext* context,
                const v1::ExportSessionRequest& request)
      : service_(service), in_flight_(service) {
    if (RefusedUnavailable(*service, this) ||
        RefusedCaller(*service, *context, {Method::kExportSession, {request.session()}, ""},
                      this)) {
      return;
    }
    if (absl::Status s = CheckRoutedAndServed(*service, *context, Method::kExportSession, request);
        !s.ok()) {
      Finish(ToGrpcStatus(s));
      return;
    }
    service->call_queue().Post([this, &request] { Begin(request); });
  }
  void OnWriteDone(bool ok) override {
    const Reaction reaction(this, Channel::kWrite);
    if (!ok) return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    service_->call_queue().Post([this] { Next(); });
  }
  void OnDone() override {
    JoinReactions();
    delete this;
  }

 private:
  // On the call threads, as Next: both read the store.
  void Begin(const v1::ExportSessionRequest& request) {
    absl::StatusOr<std::unique_ptr<ExportStream>> stream =
        ExportStream::Begin(service_->manager(), FromProto(request.session()));
    if (!stream.ok()) return Finish(ToGrpcStatus(stream.status()));
    stream_ = *std::move(stream);
    Next();
  }
  void Next() {
    chunk_.Clear();
    absl::StatusOr<bool> more = stream_->Next(&chunk_);
    if (!more.ok()) return Finish(ToGrpcStatus(more.status()));
    if (!*more) return Finish(grpc::Status::OK);
    SealChunk(&chunk_);
    StartWrite(&chunk_);
  }
  DynamemService* const service_;
  DynamemService::InFlight in_flight_;
  std::unique_ptr<ExportStream> stream_;
  v1::SessionChunk chunk_;
};

// Each chunk checked and taken as it comes (ImportStream: the transitions staged in the store);
// the session is made once the client half-closes. A cancelled or refused import makes no
// session, and what it staged is dropped with the reactor.
class ImportReactor final : public TsanHandOff<grpc::ServerReadReactor<v1::SessionChunk>> {
 public:
  ImportReactor(DynamemService* service, grpc::CallbackServerContext* context,
                v1::Session* response)
      : service_(service), in_flight_(service), context_(context), response_(response) {
    if (RefusedUnavailable(*service_, this) ||
        RefusedCaller(*service_, *context_, {Method::kImportSession, {}, ""}, this)) {
      return;
    }
    import_.emplace(&service_->manager());
    StartRead(&chunk_);
  }
  void OnReadDone(bool ok) override {
    const Reaction reaction(this, Channel::kRead);
    if (ok) {
      // A stream longer than its header says is refused as soon as it is, not read on.
      if (absl::Status s = CheckChunk(chunk_, absl::StrCat("chunks[", chunks_read_, "].checksum"));
          !s.ok()) {
        return Finish(ToGrpcStatus(s));
      }
      ++chunks_read_;
      if (chunk_.has_header() && !import_->has_header()) {
        if (absl::StatusOr<Caller> c = service_->Authorize(
                *context_, {Method::kImportSession, {Named(chunk_.header().name())}, ""});
            !c.ok()) {
          return Finish(ToGrpcStatus(c.status()));
        }
        if (absl::Status s =
                CheckRoutedAndServed(*service_, *context_, Method::kImportSession, chunk_.header());
            !s.ok()) {
          return Finish(ToGrpcStatus(s));
        }
      }
      service_->call_queue().Post([this] { Add(); });
      return;
    }
    // A read fails when the client half-closes, the end of the stream, and also when it
    // cancels: a cancelled import must not create its session.
    if (context_->IsCancelled()) {
      return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the import was cancelled"));
    }
    service_->call_queue().Post([this] { Complete(); });
  }
  void OnDone() override {
    JoinReactions();
    delete this;
  }

 private:
  // On the call threads: both write the store.
  void Add() {
    if (absl::Status s = import_->Add(std::move(chunk_)); !s.ok()) return Finish(ToGrpcStatus(s));
    chunk_.Clear();
    StartRead(&chunk_);
  }
  void Complete() {
    absl::StatusOr<std::shared_ptr<Session>> session = import_->Finish();
    if (!session.ok()) return Finish(ToGrpcStatus(session.status()));
    Finish(ToGrpcStatus(ToProto((*session)->info(), response_)));
  }

  DynamemService* const service_;
  DynamemService::InFlight in_flight_;
  grpc::CallbackServerContext* const context_;
  v1::Session* const response_;
  v1::SessionChunk chunk_;
  size_t chunks_read_ = 0;
  std::optional<ImportStream> import_;  // once the call is admitted
};

// For a call that concerns every session at once: PERMISSION_DENIED unless `caller` is admin on
// every one (a token limited to some sessions is refused even where it is their admin).
absl::Status AdminEverywhere(const Caller& caller, absl::string_view method) {
  if (caller.MayEverywhere(Role::kAdmin)) return absl::OkStatus();
  return WithReason(
      absl::PermissionDeniedError(absl::StrCat(method, " needs the role 'admin' on every session")),
      reason::kRoleRequired);
}

// A consistent copy of the database (BackupDatabase in server/store/backup.h) into a file
// beside it, unlinked once open: streamed from the open file in chunks of kBackupChunkBytes,
// one read per write, then the trailer. The copy is taken before the first chunk goes out (on
// the call's thread, as an export's chunks are); the stream holds one chunk in memory.
class BackupReactor final
    : public TsanHandOff<grpc::ServerWriteReactor<v1::BackupDatabaseResponse>> {
 public:
  BackupReactor(DynamemService* service, grpc::CallbackServerContext* context)
      : service_(service), in_flight_(service) {
    if (RefusedUnavailable(*service, this)) return;
    // The copy holds every session: the admin role on every one of them.
    absl::StatusOr<Caller> caller = service->Authorize(*context, {Method::kBackupDatabase, {}, ""});
    absl::Status allowed =
        caller.ok() ? AdminEverywhere(*caller, "BackupDatabase") : caller.status();
    if (!allowed.ok()) {
      Finish(ToGrpcStatus(allowed));
      return;
    }
    service->call_queue().Post([this] { Copy(); });
  }
  ~BackupReactor() override {
    if (fd_ >= 0) close(fd_);
  }
  void OnWriteDone(bool ok) override {
    const Reaction reaction(this, Channel::kWrite);
    if (!ok) return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    service_->call_queue().Post([this] { Next(); });
  }
  void OnDone() override {
    JoinReactions();
    delete this;
  }

 private:
  // On the call threads, as Next: the copy and the reads of it wait on the disk.
  void Copy() {
    const std::string& db = service_->manager().store().path();
    static std::atomic<uint64_t> backups{0};
    const std::string copy = absl::StrCat(db, ".backup-", getpid(), "-", ++backups);
    absl::Status s = server::BackupDatabase(db, copy);
    if (s.ok()) {
      fd_ = open(copy.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd_ < 0) s = absl::InternalError(absl::StrCat("reopening the backup ", copy));
    }
    std::remove(copy.c_str());
    if (!s.ok()) return Finish(ToGrpcStatus(s));
    created_unix_micros_ = absl::ToUnixMicros(absl::Now());
    Next();
  }
  void Next() {
    if (trailer_sent_) return Finish(grpc::Status::OK);
    response_.Clear();
    std::string* data = response_.mutable_data();
    data->resize(v1::kBackupChunkBytes);
    ssize_t n;
    do {
      n = read(fd_, data->data(), data->size());
    } while (n < 0 && errno == EINTR);
    if (n < 0) {
      return Finish(ToGrpcStatus(
          absl::InternalError(absl::StrCat("reading the backup copy: ", std::strerror(errno)))));
    }
    data->resize(n);
    checksum_.Update(*data);
    if (n == 0) {
      v1::BackupTrailer* trailer = response_.mutable_trailer();
      trailer->set_size_bytes(checksum_.size());
      trailer->set_xxh3_64(checksum_.digest());
      trailer->set_created_unix_micros(created_unix_micros_);
      trailer_sent_ = true;
    }
    StartWrite(&response_);
  }

  DynamemService* const service_;
  DynamemService::InFlight in_flight_;
  int fd_ = -1;
  int64_t created_unix_micros_ = 0;
  v1::BackupChecksum checksum_;
  v1::BackupDatabaseResponse response_;
  bool trailer_sent_ = false;
};

}  // namespace

DynamemService::InFlight::InFlight(DynamemService* service) : service_(service) {
  absl::MutexLock lock(&service_->calls_mu_);
  ++service_->calls_;
}

DynamemService::InFlight::~InFlight() {
  absl::MutexLock lock(&service_->calls_mu_);
  --service_->calls_;
}

DynamemService::StreamSlot::StreamSlot(DynamemService* service) : service_(service) {
  if (service_->open_streams_.fetch_add(1) < service_->limits_.max_streams) return;
  status_ = WithRetryDelay(
      WithReason(absl::ResourceExhaustedError(
                     absl::StrCat("the daemon holds its maximum of ", service_->limits_.max_streams,
                                  " open Control and Ingest streams (--max_streams): retry later")),
                 reason::kQuotaExceeded),
      absl::Seconds(1));
}

DynamemService::StreamSlot::~StreamSlot() { service_->open_streams_.fetch_sub(1); }

absl::StatusOr<Caller> DynamemService::Authorize(const grpc::CallbackServerContext& context,
                                                 const Access& access) {
  if (authorizer_ == nullptr) return Caller::Anyone();
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  absl::string_view header;
  if (it != metadata.end()) header = absl::string_view(it->second.data(), it->second.size());
  absl::StatusOr<Caller> caller =
      authorizer_->Authenticate(it == metadata.end() ? nullptr : &header);
  if (!caller.ok()) return caller.status();
  const Role role = RequiredRole(access.method);
  if (caller->MayEverywhere(role)) return caller;
  if (!caller->MayAnywhere(role)) return Denied(access.method, "");
  for (const v1::SessionRef& ref : access.sessions) {
    std::string name = SessionNameOf(ref);
    if (ref.ref_case() == v1::SessionRef::kId) {
      // An id names no session to match: the session's own name does (NOT_FOUND says nothing
      // of any name).
      absl::StatusOr<std::shared_ptr<Session>> session = manager().Find(FromProto(ref));
      if (!session.ok()) return session.status();
      name = (*session)->name();
    }
    // An unset ref concerns no session; the handler refuses it.
    if (!name.empty() && !caller->May(role, name)) return Denied(access.method, name);
  }
  if (!access.snapshot.empty()) {
    absl::StatusOr<std::vector<SnapshotInfo>> snapshots = manager().ListSnapshots();
    if (!snapshots.ok()) return snapshots.status();
    for (const SnapshotInfo& s : *snapshots) {
      if (s.name == access.snapshot && !caller->May(role, s.session_name)) {
        return Denied(access.method, s.session_name);
      }
    }
  }
  return caller;
}

ReplicaPlace DynamemService::replica() const {
  absl::MutexLock lock(&replica_mu_);
  return replica_;
}

void DynamemService::set_replica(const ReplicaPlace& place) {
  absl::MutexLock lock(&replica_mu_);
  replica_ = place;
}

void DynamemService::RecordReplicaAt(std::string db_path, const ReplicaPlace& flags) {
  absl::MutexLock lock(&replica_mu_);
  replica_db_path_ = std::move(db_path);
  replica_flags_ = flags;
}

absl::Status DynamemService::CheckServed(Method method, const std::string& name) {
  const ReplicaPlace place = replica();
  if (name.empty() || place.Owns(name)) return absl::OkStatus();
  const uint32_t owner = OwnerOf(name, place.count);
  const std::string self = place.leaving() ? absl::StrCat("replica ", place.index, ", leaving")
                                           : absl::StrCat("replica ", place.index);
  if (manager().Find(server::SessionRef::Named(name)).ok()) {
    switch (method) {
      case Method::kControl:
      case Method::kIngest:
      case Method::kCreateSnapshot:
      case Method::kRestoreSnapshot:
      case Method::kCreateSession:
      case Method::kImportSession:
        return WithRetryDelay(WithReason(absl::UnavailableError(absl::StrCat(
                                             "session '", name, "' is being moved to replica ",
                                             owner, " of ", place.count, " (this is ", self, ")")),
                                         reason::kSessionMoving),
                              absl::Seconds(1));
      default:
        return absl::OkStatus();
    }
  }
  return WithReason(absl::FailedPreconditionError(
                        absl::StrCat("session '", name, "' belongs to replica ", owner, " of ",
                                     place.count, ", not to this one (", self, ")")),
                    reason::kWrongReplica);
}

absl::Status DynamemService::Availability() const {
  if (shutting_down_.load()) {
    return WithReason(absl::UnavailableError("dynamemd is shutting down"), reason::kShuttingDown);
  }
  if (manager_.load(std::memory_order_acquire) == nullptr) {
    return WithReason(absl::UnavailableError("dynamemd is loading its sessions"), reason::kLoading);
  }
  return absl::OkStatus();
}

bool DynamemService::AwaitNoCalls(absl::Duration timeout) {
  absl::MutexLock lock(&calls_mu_);
  bool (*const none)(int*) = [](int* calls) { return *calls == 0; };
  return calls_mu_.AwaitWithTimeout(absl::Condition(none, &calls_), timeout);
}

grpc::ServerUnaryReactor* DynamemService::CreateSession(grpc::CallbackServerContext* context,
                                                        const v1::CreateSessionRequest* request,
                                                        v1::Session* response) {
  return OffloadedUnary(
      this, context, request, {Method::kCreateSession, {Named(request->name())}, ""},
      [this, request, response](const Caller&) -> absl::Status {
        absl::StatusOr<std::shared_ptr<Session>> session = manager().Create(FromProto(*request));
        if (!session.ok()) return session.status();
        return ToProto((*session)->info(), response);
      });
}

grpc::ServerUnaryReactor* DynamemService::GetSession(grpc::CallbackServerContext* context,
                                                     const v1::GetSessionRequest* request,
                                                     v1::Session* response) {
  return UnaryOnSession(this, context, *request, Method::kGetSession,
                        [&](Session& session) { return ToProto(session.info(), response); });
}

grpc::ServerUnaryReactor* DynamemService::ListSessions(grpc::CallbackServerContext* context,
                                                       const v1::ListSessionsRequest* request,
                                                       v1::ListSessionsResponse* response) {
  return Unary(this, context, *request, {Method::kListSessions, {}, ""},
               [&](const Caller& caller) -> absl::Status {
                 const std::vector<ListedSession> readable = Readable(caller, manager());
                 absl::Status converted;
                 absl::Status paged =
                     Page("sessions", readable, request->page_size(), request->page_token(),
                          response->mutable_next_page_token(), [&](const ListedSession& s) {
                            absl::Status c = ListingToProto(s, response->add_sessions());
                            if (converted.ok()) converted = std::move(c);
                          });
                 return paged.ok() ? converted : paged;
               });
}

grpc::ServerUnaryReactor* DynamemService::DeleteSession(grpc::CallbackServerContext* context,
                                                        const v1::DeleteSessionRequest* request,
                                                        v1::DeleteSessionResponse* response) {
  return OffloadedUnary(
      this, context, request, {Method::kDeleteSession, {request->session()}, ""},
      [this, request](const Caller&) { return manager().Delete(FromProto(request->session())); });
}

grpc::ServerUnaryReactor* DynamemService::RepairSession(grpc::CallbackServerContext* context,
                                                        const v1::RepairSessionRequest* request,
                                                        v1::RepairSessionResponse* response) {
  return OffloadedUnary(
      this, context, request, {Method::kRepairSession, {request->session()}, ""},
      [this, request, response](const Caller&) -> absl::Status {
        absl::StatusOr<SessionManager::Repaired> repaired =
            manager().Repair(FromProto(request->session()));
        if (!repaired.ok()) return repaired.status();
        if (absl::Status s = ToProto(repaired->session->info(), response->mutable_session());
            !s.ok()) {
          return s;
        }
        response->set_kept_transitions(static_cast<uint64_t>(repaired->report.kept_transitions));
        response->set_dropped_transitions(
            static_cast<uint64_t>(repaired->report.dropped_transitions));
        response->set_dropped_agent_state(repaired->report.dropped_checkpoint);
        response->set_dropped_client_watermarks(
            static_cast<uint64_t>(repaired->report.dropped_watermarks));
        response->set_finding(repaired->finding);
        return absl::OkStatus();
      });
}

grpc::ServerBidiReactor<v1::ControlRequest, v1::ControlResponse>* DynamemService::Control(
    grpc::CallbackServerContext* context) {
  return new ControlReactor(this, context);
}

grpc::ServerBidiReactor<v1::IngestRequest, v1::IngestResponse>* DynamemService::Ingest(
    grpc::CallbackServerContext* context) {
  return new IngestReactor(this, context);
}

grpc::ServerUnaryReactor* DynamemService::Act(grpc::CallbackServerContext* context,
                                              const v1::ActRequest* request,
                                              v1::ActResponse* response) {
  return UnaryOnSession(
      this, context, *request, Method::kAct, [&](Session& session) -> absl::Status {
        absl::StatusOr<ActAnswer> answer =
            session.Act(absl::MakeConstSpan(request->state().data(), request->state().size()),
                        request->explore());
        if (!answer.ok()) return answer.status();
        ToProto(*answer, response);
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* DynamemService::Predict(grpc::CallbackServerContext* context,
                                                  const v1::PredictRequest* request,
                                                  v1::PredictResponse* response) {
  return OffloadedUnaryOnSession(
      this, context, request, Method::kPredict,
      [request, response](Session& session) -> absl::Status {
        const auto predictions = session.Predict(FromProto(request->queries()));
        if (!predictions.ok()) return predictions.status();
        for (const ForwardAnswer& p : *predictions) {
          dynamem::ToProto(p, session.state_names(), response->add_predictions());
        }
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* DynamemService::LeadIn(grpc::CallbackServerContext* context,
                                                 const v1::LeadInRequest* request,
                                                 v1::LeadInResponse* response) {
  return OffloadedUnaryOnSession(
      this, context, request, Method::kLeadIn,
      [request, response](Session& session) -> absl::Status {
        absl::StatusOr<std::vector<LeadInAnswer>> lead_ins =
            session.LeadIn(absl::MakeConstSpan(request->target().data(), request->target().size()));
        if (!lead_ins.ok()) return lead_ins.status();
        for (const LeadInAnswer& lead_in : *lead_ins) {
          dynamem::ToProto(lead_in, session.state_names(), response->add_lead_ins());
        }
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* DynamemService::GetClient(grpc::CallbackServerContext* context,
                                                    const v1::GetClientRequest* request,
                                                    v1::ClientState* response) {
  return UnaryOnSession(
      this, context, *request, Method::kGetClient, [&](Session& session) -> absl::Status {
        absl::StatusOr<std::string> control = ClientKey("c:", request->client_id());
        if (!control.ok()) return control.status();
        const Session::Numbering steps = session.ClientNumbering(*control);
        const Session::Numbering batches =
            session.ClientNumbering(*ClientKey("i:", request->client_id()));
        response->set_control_last_step(steps.last);
        response->set_control_durable_step(steps.durable);
        response->set_ingest_last_sequence(batches.last);
        response->set_ingest_durable_sequence(batches.durable);
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* DynamemService::GetStats(grpc::CallbackServerContext* context,
                                                   const v1::GetStatsRequest* request,
                                                   v1::Stats* response) {
  return UnaryOnSession(this, context, *request, Method::kGetStats, [&](Session& session) {
    ToProto(session.Stats(), response);
    response->set_daemon_estimated_bytes(manager().EstimatedBytes());
    response->set_memory_budget_bytes(manager().memory_budget_bytes());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* DynamemService::CreateSnapshot(grpc::CallbackServerContext* context,
                                                         const v1::CreateSnapshotRequest* request,
                                                         v1::Snapshot* response) {
  return OffloadedUnary(this, context, request, {Method::kCreateSnapshot, {request->session()}, ""},
                        [this, request, response](const Caller&) -> absl::Status {
                          absl::StatusOr<SnapshotInfo> snapshot =
                              manager().CreateSnapshot(FromProto(*request));
                          if (!snapshot.ok()) return snapshot.status();
                          ToProto(*snapshot, response);
                          return absl::OkStatus();
                        });
}

grpc::ServerUnaryReactor* DynamemService::ListSnapshots(grpc::CallbackServerContext* context,
                                                        const v1::ListSnapshotsRequest* request,
                                                        v1::ListSnapshotsResponse* response) {
  return OffloadedUnary(
      this, context, request, {Method::kListSnapshots, {}, ""},
      [this, request, response](const Caller& caller) -> absl::Status {
        absl::StatusOr<std::vector<SnapshotInfo>> snapshots = manager().ListSnapshots();
        if (!snapshots.ok()) return snapshots.status();
        std::vector<SnapshotInfo> readable;
        for (SnapshotInfo& s : *snapshots) {
          if (caller.May(Role::kRead, s.session_name)) readable.push_back(std::move(s));
        }
        return Page("snapshots", readable, request->page_size(), request->page_token(),
                    response->mutable_next_page_token(),
                    [&](const SnapshotInfo& s) { ToProto(s, response->add_snapshots()); });
      });
}

grpc::ServerUnaryReactor* DynamemService::RestoreSnapshot(grpc::CallbackServerContext* context,
                                                          const v1::RestoreSnapshotRequest* request,
                                                          v1::Session* response) {
  return OffloadedUnary(this, context, request,
                        {Method::kRestoreSnapshot, {RestoreTarget(*request)}, request->snapshot()},
                        [this, request, response](const Caller&) -> absl::Status {
                          absl::StatusOr<std::shared_ptr<Session>> session =
                              manager().RestoreSnapshot(FromProto(*request));
                          if (!session.ok()) return session.status();
                          return ToProto((*session)->info(), response);
                        });
}

grpc::ServerUnaryReactor* DynamemService::DeleteSnapshot(grpc::CallbackServerContext* context,
                                                         const v1::DeleteSnapshotRequest* request,
                                                         v1::DeleteSnapshotResponse* response) {
  return OffloadedUnary(
      this, context, request, {Method::kDeleteSnapshot, {}, request->snapshot()},
      [this, request](const Caller&) { return manager().DeleteSnapshot(request->snapshot()); });
}

grpc::ServerWriteReactor<v1::SessionChunk>* DynamemService::ExportSession(
    grpc::CallbackServerContext* context, const v1::ExportSessionRequest* request) {
  return new ExportReactor(this, context, *request);
}

grpc::ServerReadReactor<v1::SessionChunk>* DynamemService::ImportSession(
    grpc::CallbackServerContext* context, v1::Session* response) {
  return new ImportReactor(this, context, response);
}

grpc::ServerUnaryReactor* DynamemService::GetServerInfo(grpc::CallbackServerContext* context,
                                                        const v1::GetServerInfoRequest* request,
                                                        v1::ServerInfo* response) {
  return Unary(this, context, *request, {Method::kGetServerInfo, {}, ""},
               [&](const Caller&) -> absl::Status {
                 response->set_version(v1::kVersion);
                 response->set_api_package(v1::kApiPackage);
                 response->set_api_major(v1::kApiMajor);
                 response->set_api_minor(v1::kApiMinor);
                 for (const std::string& feature : features_) response->add_features(feature);
                 const absl::Time now = absl::Now();
                 response->set_started_unix_micros(absl::ToUnixMicros(started_));
                 response->set_uptime_micros(absl::ToInt64Microseconds(now - started_));
                 return absl::OkStatus();
               });
}

grpc::ServerUnaryReactor* DynamemService::GetReplica(grpc::CallbackServerContext* context,
                                                     const v1::GetReplicaRequest* request,
                                                     v1::Replica* response) {
  return Unary(this, context, *request, {Method::kGetReplica, {}, ""}, [&](const Caller&) {
    const ReplicaPlace place = replica();
    response->set_count(place.count);
    response->set_index(place.index);
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* DynamemService::SetReplica(grpc::CallbackServerContext* context,
                                                     const v1::SetReplicaRequest* request,
                                                     v1::Replica* response) {
  return OffloadedUnary(
      this, context, request, {Method::kSetReplica, {}, ""},
      [this, request, response](const Caller& caller) -> absl::Status {
        // The place decides which sessions this replica serves: every session's admin.
        if (absl::Status s = AdminEverywhere(caller, "SetReplica"); !s.ok()) return s;
        const ReplicaPlace place{request->replica().count(), request->replica().index()};
        if (absl::Status s = CheckReplicaPlace(place, "replica.count", "replica.index",
                                               /*allow_leaving=*/true);
            !s.ok()) {
          return s;
        }
        // Recorded before it holds, under the lock, so that the file is the place last set.
        absl::MutexLock lock(&replica_mu_);
        if (!replica_db_path_.empty()) {
          if (absl::Status s = SaveReplicaRecord(replica_db_path_, {place, replica_flags_});
              !s.ok()) {
            return s;
          }
        }
        replica_ = place;
        *response = request->replica();
        return absl::OkStatus();
      });
}

grpc::ServerWriteReactor<v1::BackupDatabaseResponse>* DynamemService::BackupDatabase(
    grpc::CallbackServerContext* context, const v1::BackupDatabaseRequest*) {
  return new BackupReactor(this, context);
}

}  // namespace dynamem::server
