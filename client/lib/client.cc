#include "client/lib/client.h"

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/lib/async_call.h"
#include "client/lib/durable_file.h"
#include "client/lib/grpc_status.h"
#include "client/lib/request_check.h"
#include "client/lib/session_file.h"
#include "dynamem/v1/version.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/support/client_interceptor.h"
#include "proto/convert/chunk_checksum.h"
#include "proto/dynamem/v1/backup_checksum.h"
#include "proto/dynamem/v1/limits.h"

namespace dynamem {
namespace {

using Stub = v1::Dynamem::Stub;

using ExportCall = AsyncCall<grpc::ClientAsyncReaderInterface<v1::SessionChunk>>;
using ImportCall = AsyncCall<grpc::ClientAsyncWriterInterface<v1::SessionChunk>>;
using BackupCall = AsyncCall<grpc::ClientAsyncReaderInterface<v1::BackupDatabaseResponse>>;

// Adds `authorization: Bearer TOKEN` to every call of the channel.
class TokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(const std::string* header) : header_(header) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", *header_);
    }
    methods->Proceed();
  }

 private:
  const std::string* const header_;  // the factory's
};

class TokenInterceptorFactory final : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(absl::string_view token)
      : header_(absl::StrCat("Bearer ", token)) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo*) override {
    return new TokenInterceptor(&header_);
  }

 private:
  const std::string header_;
};

absl::StatusOr<std::string> ReadFile(const std::string& path, absl::string_view field) {
  std::ifstream file(path, std::ios::binary);
  if (!file) {
    return absl::NotFoundError(absl::StrCat("ClientOptions.", field, ": cannot read ", path));
  }
  std::ostringstream text;
  text << file.rdbuf();
  return text.str();
}

// The token to send (empty: none), from the options or the environment; the messages never
// quote it.
absl::StatusOr<std::string> TokenOf(const ClientOptions& options) {
  std::string token = options.token;
  if (token.empty() && !options.token_file.empty()) {
    absl::StatusOr<std::string> text = ReadFile(options.token_file, "token_file");
    if (!text.ok()) return text.status();
    token = std::string(absl::StripAsciiWhitespace(*text));
    if (token.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("ClientOptions.token_file: ", options.token_file, " holds no token"));
    }
  }
  if (token.empty()) {
    if (const char* env = std::getenv("DYNAMEM_TOKEN"); env != nullptr) token = env;
  }
  for (const char c : token) {
    if (c < 0x21 || c > 0x7e) {
      return absl::InvalidArgumentError(
          "ClientOptions.token must be printable ASCII without spaces");
    }
  }
  return token;
}

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> CredentialsOf(
    const ClientOptions& options) {
  if (!options.tls()) return grpc::InsecureChannelCredentials();
  grpc::SslCredentialsOptions ssl;
  const std::pair<const std::string*, std::string*> files[] = {
      {&options.tls_ca, &ssl.pem_root_certs},
      {&options.tls_cert, &ssl.pem_cert_chain},
      {&options.tls_key, &ssl.pem_private_key}};
  const absl::string_view fields[] = {"tls_ca", "tls_cert", "tls_key"};
  for (int i = 0; i < 3; ++i) {
    if (files[i].first->empty()) continue;
    absl::StatusOr<std::string> pem = ReadFile(*files[i].first, fields[i]);
    if (!pem.ok()) return pem.status();
    *files[i].second = *std::move(pem);
  }
  return grpc::SslCredentials(ssl);
}

template <typename T>
std::vector<T> ToVector(google::protobuf::RepeatedPtrField<T>* field) {
  return std::vector<T>(std::make_move_iterator(field->begin()),
                        std::make_move_iterator(field->end()));
}

}  // namespace

absl::Status ClientOptions::Validate() const {
  if (address.empty()) return absl::InvalidArgumentError("ClientOptions.address must be non-empty");
  if (timeout <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError(
        absl::StrCat("ClientOptions.timeout must be > 0, got ", absl::FormatDuration(timeout)));
  }
  if (!token.empty() && !token_file.empty()) {
    return absl::InvalidArgumentError(
        "ClientOptions.token and ClientOptions.token_file: give one or neither");
  }
  if (tls_cert.empty() != tls_key.empty()) {
    return absl::InvalidArgumentError(
        "ClientOptions.tls_cert and ClientOptions.tls_key go together: give both or neither");
  }
  return absl::OkStatus();
}

v1::SessionRef SessionName(absl::string_view name) {
  v1::SessionRef ref;
  ref.set_name(std::string(name));
  return ref;
}

v1::SessionRef SessionId(uint64_t id) {
  v1::SessionRef ref;
  ref.set_id(id);
  return ref;
}

Client::Client(const ClientOptions& options, std::shared_ptr<grpc::Channel> channel)
    : options_(options), channel_(std::move(channel)), stub_(v1::Dynamem::NewStub(channel_)) {}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const ClientOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(v1::kMaxMessageBytes);
  arguments.SetMaxSendMessageSize(v1::kMaxMessageBytes);
  absl::StatusOr<std::string> token = TokenOf(options);
  if (!token.ok()) return token.status();
  absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> credentials = CredentialsOf(options);
  if (!credentials.ok()) return credentials.status();
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  if (!token->empty()) interceptors.push_back(std::make_unique<TokenInterceptorFactory>(*token));
  std::shared_ptr<grpc::Channel> channel = grpc::experimental::CreateCustomChannelWithInterceptors(
      options.address, *credentials, arguments, std::move(interceptors));
  if (!channel->WaitForConnected(absl::ToChronoTime(absl::Now() + options.timeout))) {
    return absl::UnavailableError(absl::StrCat(
        "cannot connect to dynamemd at ", options.address, " within ",
        absl::FormatDuration(options.timeout),
        options.tls() ? " (TLS: is the daemon's certificate signed by tls_ca and valid for the "
                        "address, and does it require a client certificate?)"
                      : ""));
  }
  std::unique_ptr<Client> client(new Client(options, std::move(channel)));
  absl::StatusOr<v1::ServerInfo> info = client->GetServerInfo();
  std::string mismatch;
  if (info.ok()) {
    mismatch = VersionMismatch(*info, options.address);
    if (info->api_major() != v1::kApiMajor) {
      return absl::FailedPreconditionError(
          absl::StrCat(mismatch, ": another major version of the API, not compatible"));
    }
  } else if (absl::IsUnimplemented(info.status())) {
    mismatch = absl::StrCat("dynamemd at ", options.address,
                            " has no GetServerInfo: it is older than this client (", v1::kVersion,
                            ", API ", v1::kApiMajor, ".", v1::kApiMinor, ")");
  }
  if (!mismatch.empty() && options.warn_version_mismatch) {
    std::cerr << "dynamem: warning: " << mismatch << std::endl;
  }
  return client;
}

std::string VersionMismatch(const v1::ServerInfo& info, absl::string_view address) {
  if (info.version() == v1::kVersion && info.api_major() == v1::kApiMajor &&
      info.api_minor() == v1::kApiMinor) {
    return "";
  }
  return absl::StrCat("dynamemd at ", address, " is ", info.version(), " (", info.api_package(),
                      " API ", info.api_major(), ".", info.api_minor(), "); this client is ",
                      v1::kVersion, " (API ", v1::kApiMajor, ".", v1::kApiMinor, ")");
}

absl::StatusOr<v1::ServerInfo> Client::GetServerInfo() const {
  v1::ServerInfo response;
  if (absl::Status s = Call(&Stub::GetServerInfo, v1::GetServerInfoRequest(), &response); !s.ok()) {
    return s;
  }
  return response;
}

template <typename Request, typename Response, typename Item>
absl::Status Client::ListAll(UnaryMethod<Request, Response> method,
                             google::protobuf::RepeatedPtrField<Item>* (Response::*items)(),
                             std::vector<Item>* out) const {
  Request request;
  do {
    Response response;
    if (absl::Status s = Call(method, request, &response); !s.ok()) return s;
    for (Item& item : *(response.*items)()) out->push_back(std::move(item));
    request.set_page_token(response.next_page_token());
  } while (!request.page_token().empty());
  return absl::OkStatus();
}

template <typename Request, typename Response>
absl::Status Client::Call(UnaryMethod<Request, Response> method, const Request& request,
                          Response* response) const {
  if (absl::Status s = CheckStrings(request); !s.ok()) return s;
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + options_.timeout));
  AddSessionMetadata(&context, SessionNameOf(request));
  return FromGrpcStatus((stub_.get()->*method)(&context, request, response));
}

absl::StatusOr<v1::Session> Client::CreateSession(const std::string& name,
                                                  const v1::SessionOptions& options) const {
  v1::CreateSessionRequest request;
  request.set_name(name);
  *request.mutable_options() = options;
  v1::Session response;
  if (absl::Status s = Call(&Stub::CreateSession, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<v1::Session> Client::GetSession(const v1::SessionRef& session) const {
  v1::GetSessionRequest request;
  *request.mutable_session() = session;
  v1::Session response;
  if (absl::Status s = Call(&Stub::GetSession, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<std::vector<v1::Session>> Client::ListSessions() const {
  std::vector<v1::Session> sessions;
  if (absl::Status s =
          ListAll(&Stub::ListSessions, &v1::ListSessionsResponse::mutable_sessions, &sessions);
      !s.ok()) {
    return s;
  }
  return sessions;
}

absl::Status Client::DeleteSession(const v1::SessionRef& session) const {
  v1::DeleteSessionRequest request;
  *request.mutable_session() = session;
  v1::DeleteSessionResponse response;
  if (absl::Status s = Call(&Stub::DeleteSession, request, &response); !s.ok()) {
    return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<v1::RepairSessionResponse> Client::RepairSession(
    const v1::SessionRef& session) const {
  v1::RepairSessionRequest request;
  *request.mutable_session() = session;
  v1::RepairSessionResponse response;
  if (absl::Status s = Call(&Stub::RepairSession, request, &response); !s.ok()) return s;
  return response;
}

absl::StatusOr<v1::Replica> Client::GetReplica() const {
  v1::Replica response;
  if (absl::Status s = Call(&Stub::GetReplica, v1::GetReplicaRequest(), &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<v1::Replica> Client::SetReplica(const v1::Replica& replica) const {
  v1::SetReplicaRequest request;
  *request.mutable_replica() = replica;
  v1::Replica response;
  if (absl::Status s = Call(&Stub::SetReplica, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<v1::ActResponse> Client::Act(const v1::SessionRef& session,
                                            absl::Span<const double> state, bool explore) const {
  v1::ActRequest request;
  *request.mutable_session() = session;
  request.mutable_state()->Add(state.begin(), state.end());
  request.set_explore(explore);
  v1::ActResponse response;
  if (absl::Status s = Call(&Stub::Act, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<std::vector<v1::Prediction>> Client::Predict(
    const v1::SessionRef& session, absl::Span<const v1::PredictQuery> queries) const {
  v1::PredictRequest request;
  *request.mutable_session() = session;
  request.mutable_queries()->Add(queries.begin(), queries.end());
  v1::PredictResponse response;
  if (absl::Status s = Call(&Stub::Predict, request, &response); !s.ok()) {
    return s;
  }
  if (response.predictions_size() != static_cast<int>(queries.size())) {
    return absl::InternalError(absl::StrCat("Predict: ", response.predictions_size(),
                                            " predictions for ", queries.size(), " queries"));
  }
  return ToVector(response.mutable_predictions());
}

absl::StatusOr<std::vector<v1::LeadIn>> Client::LeadIn(const v1::SessionRef& session,
                                                       absl::Span<const double> target) const {
  v1::LeadInRequest request;
  *request.mutable_session() = session;
  request.mutable_target()->Add(target.begin(), target.end());
  v1::LeadInResponse response;
  if (absl::Status s = Call(&Stub::LeadIn, request, &response); !s.ok()) {
    return s;
  }
  return ToVector(response.mutable_lead_ins());
}

absl::StatusOr<v1::Stats> Client::GetStats(const v1::SessionRef& session) const {
  v1::GetStatsRequest request;
  *request.mutable_session() = session;
  v1::Stats response;
  if (absl::Status s = Call(&Stub::GetStats, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<v1::ClientState> Client::GetClient(const v1::SessionRef& session,
                                                  const std::string& client_id) const {
  v1::GetClientRequest request;
  *request.mutable_session() = session;
  request.set_client_id(client_id);
  v1::ClientState response;
  if (absl::Status s = Call(&Stub::GetClient, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<v1::Snapshot> Client::CreateSnapshot(const v1::SessionRef& session,
                                                    const std::string& name) const {
  v1::CreateSnapshotRequest request;
  *request.mutable_session() = session;
  request.set_name(name);
  v1::Snapshot response;
  if (absl::Status s = Call(&Stub::CreateSnapshot, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<std::vector<v1::Snapshot>> Client::ListSnapshots() const {
  std::vector<v1::Snapshot> snapshots;
  if (absl::Status s =
          ListAll(&Stub::ListSnapshots, &v1::ListSnapshotsResponse::mutable_snapshots, &snapshots);
      !s.ok()) {
    return s;
  }
  return snapshots;
}

absl::StatusOr<v1::Session> Client::RestoreSnapshot(const std::string& snapshot,
                                                    const std::string& new_session) const {
  v1::RestoreSnapshotRequest request;
  request.set_snapshot(snapshot);
  request.set_new_session(new_session);
  v1::Session response;
  if (absl::Status s = Call(&Stub::RestoreSnapshot, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::StatusOr<v1::Session> Client::RestoreSnapshotInto(const std::string& snapshot,
                                                        const v1::SessionRef& replace) const {
  v1::RestoreSnapshotRequest request;
  request.set_snapshot(snapshot);
  *request.mutable_replace() = replace;
  v1::Session response;
  if (absl::Status s = Call(&Stub::RestoreSnapshot, request, &response); !s.ok()) {
    return s;
  }
  return response;
}

absl::Status Client::DeleteSnapshot(const std::string& snapshot) const {
  v1::DeleteSnapshotRequest request;
  request.set_snapshot(snapshot);
  v1::DeleteSnapshotResponse response;
  if (absl::Status s = Call(&Stub::DeleteSnapshot, request, &response); !s.ok()) {
    return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<uint64_t> Client::Export(const v1::SessionRef& session,
                                        const std::string& path) const {
  absl::StatusOr<std::unique_ptr<SessionFileWriter>> file = SessionFileWriter::Create(path);
  if (!file.ok()) return file.status();
  v1::ExportSessionRequest request;
  *request.mutable_session() = session;
  if (absl::Status s = CheckStrings(request); !s.ok()) return s;
  ExportCall call(options_.address, "ExportSession", options_.timeout);
  AddSessionMetadata(call.context(), SessionNameOf(request));
  if (absl::Status s =
          call.Start(stub_->PrepareAsyncExportSession(call.context(), request, call.queue()));
      !s.ok()) {
    return s;
  }
  v1::SessionChunk chunk;
  while (true) {
    call.StartRead(&chunk);
    absl::StatusOr<bool> read = call.AwaitRead();
    if (!read.ok()) return read.status();
    if (!*read) break;
    if (absl::Status s = (*file)->Append(chunk); !s.ok()) return s;
  }
  if (absl::Status s = call.Finish(); !s.ok()) return s;
  if (absl::Status s = (*file)->Commit(); !s.ok()) return s;
  return (*file)->transitions();
}

absl::StatusOr<v1::Session> Client::Import(const std::string& path,
                                           const std::string& new_name) const {
  absl::StatusOr<std::unique_ptr<SessionFileReader>> file = SessionFileReader::Open(path);
  if (!file.ok()) return file.status();
  v1::SessionChunk header;
  *header.mutable_header() = (*file)->header();
  if (!new_name.empty()) header.mutable_header()->set_name(new_name);
  SealChunk(&header);  // the file's transition chunks keep their own
  // Only the header carries strings; the transition chunks are numbers.
  if (absl::Status s = CheckStrings(header); !s.ok()) return s;
  v1::Session session;
  ImportCall call(options_.address, "ImportSession", options_.timeout);
  AddSessionMetadata(call.context(), SessionNameOf(header.header()));
  if (absl::Status s =
          call.Start(stub_->PrepareAsyncImportSession(call.context(), &session, call.queue()));
      !s.ok()) {
    return s;
  }
  v1::SessionChunk chunk = std::move(header);
  while (true) {
    if (absl::Status s = call.Write(chunk); !s.ok()) return s;
    absl::StatusOr<bool> more = (*file)->Next(&chunk);
    // On a damaged file the call is cancelled (by the destructor) before the server has seen
    // the end of the stream, so no session is created from part of it.
    if (!more.ok()) return more.status();
    if (!*more) break;
  }
  if (absl::Status s = call.WritesDone(); !s.ok()) return s;
  if (absl::Status s = call.Finish(); !s.ok()) return s;
  return session;
}

absl::StatusOr<v1::BackupTrailer> Client::Backup(const std::string& path) const {
  absl::StatusOr<std::unique_ptr<DurableFile>> file = DurableFile::Create(path);
  if (!file.ok()) return file.status();
  BackupCall call(options_.address, "BackupDatabase", options_.timeout);
  v1::BackupDatabaseRequest request;
  if (absl::Status s =
          call.Start(stub_->PrepareAsyncBackupDatabase(call.context(), request, call.queue()));
      !s.ok()) {
    return s;
  }
  v1::BackupChecksum checksum;
  v1::BackupDatabaseResponse response;
  std::optional<v1::BackupTrailer> trailer;
  while (true) {
    call.StartRead(&response);
    absl::StatusOr<bool> read = call.AwaitRead();
    if (!read.ok()) return read.status();
    if (!*read) break;
    if (trailer.has_value()) {
      return absl::DataLossError(
          absl::StrCat(path, ": the backup stream went on past its trailer"));
    }
    checksum.Update(response.data());
    if (absl::Status s = (*file)->Append(response.data()); !s.ok()) return s;
    if (response.has_trailer()) trailer = response.trailer();
  }
  if (absl::Status s = call.Finish(); !s.ok()) return s;
  if (!trailer.has_value()) {
    return absl::DataLossError(absl::StrCat(path, ": the backup stream ended without its trailer"));
  }
  if (trailer->size_bytes() != checksum.size() || trailer->xxh3_64() != checksum.digest()) {
    return absl::DataLossError(absl::StrCat(
        path, ": the backup received (", checksum.size(), " bytes) does not match its trailer (",
        trailer->size_bytes(), " bytes, another checksum): not written"));
  }
  if (absl::Status s = (*file)->Commit(); !s.ok()) return s;
  return *trailer;
}

absl::StatusOr<std::unique_ptr<ControlLoop>> Client::OpenControl(
    const v1::SessionRef& session, const ControlLoopOptions& options) const {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  {  // the strings every step of the stream carries
    v1::ControlRequest request;
    *request.mutable_session() = session;
    request.set_client_id(options.client_id);
    if (absl::Status s = CheckStrings(request); !s.ok()) return s;
  }
  ControlLoopOptions numbered = options;
  if (numbered.first_step == 0) {
    absl::StatusOr<v1::ClientState> state = GetClient(session, options.client_id);
    if (!state.ok()) return state.status();
    numbered.first_step = state->control_last_step() + 1;
  }
  std::unique_ptr<ControlLoop> loop(
      new ControlLoop(stub_.get(), options_.address, options_.timeout, session, numbered));
  if (absl::Status s = loop->Open(); !s.ok()) return s;
  return loop;
}

absl::StatusOr<std::unique_ptr<IngestStream>> Client::OpenIngest(
    const v1::SessionRef& session, const std::string& client_id) const {
  if (client_id.empty()) {
    return absl::InvalidArgumentError("OpenIngest: client_id must be non-empty");
  }
  {  // the strings every batch of the stream carries
    v1::IngestRequest request;
    *request.mutable_session() = session;
    request.set_client_id(client_id);
    if (absl::Status s = CheckStrings(request); !s.ok()) return s;
  }
  auto call = std::make_unique<IngestStream::Call>(options_.address, "Ingest", options_.timeout);
  AddSessionMetadata(call->context(), SessionNameOf(session));
  if (absl::Status s = call->Start(stub_->PrepareAsyncIngest(call->context(), call->queue()));
      !s.ok()) {
    return s;
  }
  return std::unique_ptr<IngestStream>(
      new IngestStream(options_.address, session, client_id, std::move(call)));
}

}  // namespace dynamem
