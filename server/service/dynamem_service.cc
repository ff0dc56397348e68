#include "server/service/dynamem_service.h"

#include <algorithm>
#include <deque>
#include <iterator>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "proto/convert/admin.h"
#include "proto/convert/predictions.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/session_metadata.h"
#include "proto/convert/stored_options.h"
#include "proto/convert/transitions.h"
#include "server/service/grpc_status.h"
#include "server/service/session_stream.h"

namespace dynamem::server {
namespace {

absl::Status ShuttingDown() {
  return WithReason(absl::UnavailableError("dynamemd is shutting down"), reason::kShuttingDown);
}

// A unary call, counted in flight until gRPC is done with it.
class UnaryReactor final : public grpc::ServerUnaryReactor {
 public:
  explicit UnaryReactor(DynamemService* service) : in_flight_(service) {}
  void OnDone() override { delete this; }

 private:
  DynamemService::InFlight in_flight_;
};

// A call whose dynamem-session metadata names another session than its request does (a proxy
// routes on the metadata, so such a call may have reached the wrong daemon).
absl::Status CheckRouted(const grpc::CallbackServerContext& context, const std::string& name) {
  if (name.empty()) return absl::OkStatus();
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find(kSessionMetadataKey);
  if (it == metadata.end() || absl::string_view(it->second.data(), it->second.size()) == name) {
    return absl::OkStatus();
  }
  return WithReason(
      absl::InvalidArgumentError(absl::StrCat(
          "the request concerns session '", name, "' but its metadata ", kSessionMetadataKey,
          " names '", absl::string_view(it->second.data(), it->second.size()), "'")),
      reason::kSessionMetadataMismatch);
}

// Runs `handler` on the callback thread and finishes the call with its status. A call that
// begins after SIGTERM is refused: the server may cancel it any moment, even once it took
// effect. (It is counted in flight before the check, so the drain waits for the calls that
// passed it.) The caller is authorized for `access` first (DynamemService::Authorize) and
// handed to `handler`; a call whose metadata names another session is refused (CheckRouted).
template <typename Request>
grpc::ServerUnaryReactor* Unary(DynamemService* service, grpc::CallbackServerContext* context,
                                const Request& request, const DynamemService::Access& access,
                                absl::FunctionRef<absl::Status(const Caller&)> handler) {
  grpc::ServerUnaryReactor* reactor = new UnaryReactor(service);
  absl::StatusOr<Caller> caller = service->shutting_down() ? absl::StatusOr<Caller>(ShuttingDown())
                                                           : service->Authorize(*context, access);
  absl::Status status =
      caller.ok() ? CheckRouted(*context, SessionNameOf(request)) : caller.status();
  reactor->Finish(ToGrpcStatus(status.ok() ? handler(*caller) : status));
  return reactor;
}

// Unary `method` on the session that `request` names: `handler` runs with it once the caller
// is authorized for it and it is found.
template <typename Request>
grpc::ServerUnaryReactor* UnaryOnSession(DynamemService* service,
                                         grpc::CallbackServerContext* context,
                                         const Request& request, Method method,
                                         absl::FunctionRef<absl::Status(Session&)> handler) {
  return Unary(service, context, request, {method, {request.session()}, ""},
               [&](const Caller&) -> absl::Status {
                 absl::StatusOr<std::shared_ptr<Session>> session =
                     service->manager().Find(FromProto(request.session()));
                 if (!session.ok()) return session.status();
                 return handler(**session);
               });
}

const std::string& Name(const std::shared_ptr<Session>& session) { return session->name(); }
const std::string& Name(const SnapshotInfo& snapshot) { return snapshot.name; }

// A page of `items` (sorted by name) after `page_token`: what a List call answers. The token is
// the last name of the previous page, base64-encoded (opaque to clients).
template <typename Item, typename Add>
absl::Status Page(const std::vector<Item>& items, uint32_t page_size, const std::string& page_token,
                  std::string* next_page_token, Add add) {
  constexpr uint32_t kDefaultPageSize = 100, kMaxPageSize = 1000;
  const uint32_t size = page_size == 0 ? kDefaultPageSize : std::min(page_size, kMaxPageSize);
  std::string after;
  // A token holds a name (at most 128 bytes) in base64.
  if (page_token.size() > 256 ||
      (!page_token.empty() && !absl::WebSafeBase64Unescape(page_token, &after))) {
    return InvalidField("page_token", "is not a token this daemon gave");
  }
  auto it =
      std::upper_bound(items.begin(), items.end(), after,
                       [](const std::string& name, const Item& item) { return name < Name(item); });
  for (uint32_t n = 0; it != items.end() && n < size; ++it, ++n) add(*it);
  if (it != items.end()) *next_page_token = absl::WebSafeBase64Escape(Name(*std::prev(it)));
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

// Finishes a stream that begins after SIGTERM before it does anything (see Unary); true if so.
template <typename Reactor>
bool RefusedAtShutdown(const DynamemService& service, Reactor* reactor) {
  if (!service.shutting_down()) return false;
  reactor->Finish(ToGrpcStatus(ShuttingDown()));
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
// Learner, to run while the robot applies the action (a next observation that comes sooner has
// the session make it first). When the client half-closes, the stream finishes once every step
// it sent is durable, so an OK status tells the robot that nothing it sent can be lost.
class ControlReactor final
    : public grpc::ServerBidiReactor<v1::ControlRequest, v1::ControlResponse> {
 public:
  ControlReactor(DynamemService* service, grpc::CallbackServerContext* context)
      : service_(service),
        context_(context),
        in_flight_(service),
        stream_(service->NextStreamId()) {
    // A token that may not call Control anywhere is refused before the first message.
    if (RefusedAtShutdown(*service_, this) ||
        RefusedCaller(*service_, *context_, {Method::kControl, {}, ""}, this)) {
      return;
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the client closed its side
      if (session_ == nullptr) return End(grpc::Status::OK);
      return session_->WhenDurable(key_, [this](absl::Status s) { End(ToGrpcStatus(s)); });
    }
    if (service_->shutting_down()) return End(ToGrpcStatus(ShuttingDown()));
    if (session_ == nullptr) {
      if (absl::StatusOr<Caller> c =
              service_->Authorize(*context_, {Method::kControl, {request_.session()}, ""});
          !c.ok()) {
        return End(ToGrpcStatus(c.status()));
      }
      if (absl::Status s = CheckRouted(*context_, SessionNameOf(request_)); !s.ok()) {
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
    ControlAnswer answer;
    if (absl::Status s = session_->Control(key_, FromProto(request_), &answer, stream_); !s.ok()) {
      return End(ToGrpcStatus(s));
    }
    response_.Clear();
    ToProto(answer, &response_);
    StartWrite(&response_);
  }
  void OnWriteDone(bool ok) override {
    // Learned whether or not the answer arrived: the step was taken. The closure holds the
    // session, not this reactor, which may be gone by the time it runs.
    service_->learner().Post([session = session_] { session->LearnPending(); });
    if (!ok) return End(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    StartRead(&request_);
  }
  void OnDone() override {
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
  const uint64_t stream_;
  std::shared_ptr<Session> session_;
  std::string key_;  // of the client the stream drives, set with session_
  v1::ControlRequest request_;
  v1::ControlResponse response_;
};

// Batches are read on while earlier ones commit; each is acknowledged from the store's commit
// callback. The stream finishes once the client is done and every batch is acknowledged, so no
// callback can outlive the reactor.
class IngestReactor final : public grpc::ServerBidiReactor<v1::IngestRequest, v1::IngestResponse> {
 public:
  IngestReactor(DynamemService* service, grpc::CallbackServerContext* context)
      : service_(service),
        context_(context),
        in_flight_(service),
        stream_(service->NextStreamId()) {
    if (RefusedAtShutdown(*service_, this) ||
        RefusedCaller(*service_, *context_, {Method::kIngest, {}, ""}, this)) {
      return;
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) return StopReading(absl::OkStatus());
    if (service_->shutting_down()) {
      return StopReading(ShuttingDown());
    }
    if (session_ == nullptr) {
      if (absl::StatusOr<Caller> c =
              service_->Authorize(*context_, {Method::kIngest, {request_.session()}, ""});
          !c.ok()) {
        return StopReading(c.status());
      }
      if (absl::Status s = CheckRouted(*context_, SessionNameOf(request_)); !s.ok()) {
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
    StartRead(&request_);
  }

  void OnWriteDone(bool ok) override {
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
    {
      absl::MutexLock lock(&mu_);
      --pending_;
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
  const uint64_t stream_;
  std::shared_ptr<Session> session_;  // set by the first batch, read thread only
  std::string key_;                   // the client the stream feeds, attached with its first batch
  v1::IngestRequest request_;
  absl::Mutex mu_;
  std::deque<v1::IngestResponse> queue_ ABSL_GUARDED_BY(mu_);
  v1::IngestResponse current_ ABSL_GUARDED_BY(mu_);
  int pending_ ABSL_GUARDED_BY(mu_) = 0;  // batches learned, not yet committed
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool reads_done_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status error_ ABSL_GUARDED_BY(mu_);
};

// The session's chunks one write at a time (ExportStream): the log is read from the store a
// batch at a time as the client takes them, so a slow client holds one batch.
class ExportReactor final : public grpc::ServerWriteReactor<v1::SessionChunk> {
 public:
  ExportReactor(DynamemService* service, grpc::CallbackServerContext* context,
                const v1::ExportSessionRequest& request)
      : in_flight_(service) {
    if (RefusedAtShutdown(*service, this) ||
        RefusedCaller(*service, *context, {Method::kExportSession, {request.session()}, ""},
                      this)) {
      return;
    }
    if (absl::Status s = CheckRouted(*context, SessionNameOf(request)); !s.ok()) {
      Finish(ToGrpcStatus(s));
      return;
    }
    absl::StatusOr<std::unique_ptr<ExportStream>> stream =
        ExportStream::Begin(service->manager(), FromProto(request.session()));
    if (!stream.ok()) {
      Finish(ToGrpcStatus(stream.status()));
      return;
    }
    stream_ = *std::move(stream);
    Next();
  }
  void OnWriteDone(bool ok) override {
    if (!ok) return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    Next();
  }
  void OnDone() override { delete this; }

 private:
  void Next() {
    chunk_.Clear();
    absl::StatusOr<bool> more = stream_->Next(&chunk_);
    if (!more.ok()) return Finish(ToGrpcStatus(more.status()));
    if (!*more) return Finish(grpc::Status::OK);
    StartWrite(&chunk_);
  }
  DynamemService::InFlight in_flight_;
  std::unique_ptr<ExportStream> stream_;
  v1::SessionChunk chunk_;
};

// Each chunk checked and taken as it comes (ImportStream); the session is made once the client
// half-closes. A cancelled or refused import stores nothing, and what it held goes with the
// reactor.
class ImportReactor final : public grpc::ServerReadReactor<v1::SessionChunk> {
 public:
  ImportReactor(DynamemService* service, grpc::CallbackServerContext* context,
                v1::Session* response)
      : service_(service),
        in_flight_(service),
        context_(context),
        response_(response),
        import_(&service->manager()) {
    if (RefusedAtShutdown(*service_, this) ||
        RefusedCaller(*service_, *context_, {Method::kImportSession, {}, ""}, this)) {
      return;
    }
    StartRead(&chunk_);
  }
  void OnReadDone(bool ok) override {
    if (ok) {
      // A stream longer than its header says is refused as soon as it is, not read on.
      if (chunk_.has_header() && !import_.has_header()) {
        if (absl::StatusOr<Caller> c = service_->Authorize(
                *context_, {Method::kImportSession, {Named(chunk_.header().name())}, ""});
            !c.ok()) {
          return Finish(ToGrpcStatus(c.status()));
        }
        if (absl::Status s = CheckRouted(*context_, SessionNameOf(chunk_.header())); !s.ok()) {
          return Finish(ToGrpcStatus(s));
        }
      }
      if (absl::Status s = import_.Add(std::move(chunk_)); !s.ok()) {
        return Finish(ToGrpcStatus(s));
      }
      chunk_.Clear();
      StartRead(&chunk_);
      return;
    }
    // A read fails when the client half-closes, the end of the stream, and also when it
    // cancels: a cancelled import must not create its session.
    if (context_->IsCancelled()) {
      return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the import was cancelled"));
    }
    absl::StatusOr<std::shared_ptr<Session>> session = import_.Finish();
    if (!session.ok()) return Finish(ToGrpcStatus(session.status()));
    Finish(ToGrpcStatus(ToProto((*session)->info(), response_)));
  }
  void OnDone() override { delete this; }

 private:
  DynamemService* const service_;
  DynamemService::InFlight in_flight_;
  grpc::CallbackServerContext* const context_;
  v1::Session* const response_;
  v1::SessionChunk chunk_;
  ImportStream import_;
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
      absl::StatusOr<std::shared_ptr<Session>> session = manager_->Find(FromProto(ref));
      if (!session.ok()) return session.status();
      name = (*session)->name();
    }
    // An unset ref concerns no session; the handler refuses it.
    if (!name.empty() && !caller->May(role, name)) return Denied(access.method, name);
  }
  if (!access.snapshot.empty()) {
    absl::StatusOr<std::vector<SnapshotInfo>> snapshots = manager_->ListSnapshots();
    if (!snapshots.ok()) return snapshots.status();
    for (const SnapshotInfo& s : *snapshots) {
      if (s.name == access.snapshot && !caller->May(role, s.session_name)) {
        return Denied(access.method, s.session_name);
      }
    }
  }
  return caller;
}

bool DynamemService::AwaitNoCalls(absl::Duration timeout) {
  absl::MutexLock lock(&calls_mu_);
  bool (*const none)(int*) = [](int* calls) { return *calls == 0; };
  return calls_mu_.AwaitWithTimeout(absl::Condition(none, &calls_), timeout);
}

grpc::ServerUnaryReactor* DynamemService::CreateSession(grpc::CallbackServerContext* context,
                                                        const v1::CreateSessionRequest* request,
                                                        v1::Session* response) {
  return Unary(this, context, *request, {Method::kCreateSession, {Named(request->name())}, ""},
               [&](const Caller&) -> absl::Status {
                 absl::StatusOr<std::shared_ptr<Session>> session =
                     manager_->Create(FromProto(*request));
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
                 std::vector<std::shared_ptr<Session>> readable;
                 for (std::shared_ptr<Session>& s : manager_->List()) {
                   if (caller.May(Role::kRead, s->name())) readable.push_back(std::move(s));
                 }
                 absl::Status converted;
                 absl::Status paged = Page(
                     readable, request->page_size(), request->page_token(),
                     response->mutable_next_page_token(), [&](const std::shared_ptr<Session>& s) {
                       absl::Status c = ToProto(s->info(), response->add_sessions());
                       if (converted.ok()) converted = std::move(c);
                     });
                 return paged.ok() ? converted : paged;
               });
}

grpc::ServerUnaryReactor* DynamemService::DeleteSession(grpc::CallbackServerContext* context,
                                                        const v1::DeleteSessionRequest* request,
                                                        v1::DeleteSessionResponse* response) {
  return Unary(this, context, *request, {Method::kDeleteSession, {request->session()}, ""},
               [&](const Caller&) { return manager_->Delete(FromProto(request->session())); });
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
  return UnaryOnSession(this, context, *request, Method::kPredict,
                        [&](Session& session) -> absl::Status {
                          absl::StatusOr<std::vector<Prediction>> predictions =
                              session.Predict(FromProto(request->queries()));
                          if (!predictions.ok()) return predictions.status();
                          for (const Prediction& p : *predictions) {
                            dynamem::ToProto(p, /*is_forward=*/true, session.state_names(),
                                             response->add_predictions());
                          }
                          return absl::OkStatus();
                        });
}

grpc::ServerUnaryReactor* DynamemService::LeadIn(grpc::CallbackServerContext* context,
                                                 const v1::LeadInRequest* request,
                                                 v1::LeadInResponse* response) {
  return UnaryOnSession(
      this, context, *request, Method::kLeadIn, [&](Session& session) -> absl::Status {
        absl::StatusOr<std::vector<Prediction>> states =
            session.LeadIn(absl::MakeConstSpan(request->target().data(), request->target().size()));
        if (!states.ok()) return states.status();
        for (size_t a = 0; a < states->size(); ++a) {
          dynamem::ToProto((*states)[a], static_cast<int>(a), session.state_names(),
                           response->add_lead_ins());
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
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* DynamemService::CreateSnapshot(grpc::CallbackServerContext* context,
                                                         const v1::CreateSnapshotRequest* request,
                                                         v1::Snapshot* response) {
  return Unary(this, context, *request, {Method::kCreateSnapshot, {request->session()}, ""},
               [&](const Caller&) -> absl::Status {
                 absl::StatusOr<SnapshotInfo> snapshot =
                     manager_->CreateSnapshot(FromProto(*request));
                 if (!snapshot.ok()) return snapshot.status();
                 ToProto(*snapshot, response);
                 return absl::OkStatus();
               });
}

grpc::ServerUnaryReactor* DynamemService::ListSnapshots(grpc::CallbackServerContext* context,
                                                        const v1::ListSnapshotsRequest* request,
                                                        v1::ListSnapshotsResponse* response) {
  return Unary(this, context, *request, {Method::kListSnapshots, {}, ""},
               [&](const Caller& caller) -> absl::Status {
                 absl::StatusOr<std::vector<SnapshotInfo>> snapshots = manager_->ListSnapshots();
                 if (!snapshots.ok()) return snapshots.status();
                 std::vector<SnapshotInfo> readable;
                 for (SnapshotInfo& s : *snapshots) {
                   if (caller.May(Role::kRead, s.session_name)) readable.push_back(std::move(s));
                 }
                 return Page(readable, request->page_size(), request->page_token(),
                             response->mutable_next_page_token(),
                             [&](const SnapshotInfo& s) { ToProto(s, response->add_snapshots()); });
               });
}

grpc::ServerUnaryReactor* DynamemService::RestoreSnapshot(grpc::CallbackServerContext* context,
                                                          const v1::RestoreSnapshotRequest* request,
                                                          v1::Session* response) {
  return Unary(this, context, *request,
               {Method::kRestoreSnapshot, {RestoreTarget(*request)}, request->snapshot()},
               [&](const Caller&) -> absl::Status {
                 absl::StatusOr<std::shared_ptr<Session>> session =
                     manager_->RestoreSnapshot(FromProto(*request));
                 if (!session.ok()) return session.status();
                 return ToProto((*session)->info(), response);
               });
}

grpc::ServerUnaryReactor* DynamemService::DeleteSnapshot(grpc::CallbackServerContext* context,
                                                         const v1::DeleteSnapshotRequest* request,
                                                         v1::DeleteSnapshotResponse* response) {
  return Unary(this, context, *request, {Method::kDeleteSnapshot, {}, request->snapshot()},
               [&](const Caller&) { return manager_->DeleteSnapshot(request->snapshot()); });
}

grpc::ServerWriteReactor<v1::SessionChunk>* DynamemService::ExportSession(
    grpc::CallbackServerContext* context, const v1::ExportSessionRequest* request) {
  return new ExportReactor(this, context, *request);
}

grpc::ServerReadReactor<v1::SessionChunk>* DynamemService::ImportSession(
    grpc::CallbackServerContext* context, v1::Session* response) {
  return new ImportReactor(this, context, response);
}

}  // namespace dynamem::server
