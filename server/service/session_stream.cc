#include "server/service/session_stream.h"

#include <algorithm>
#include <iterator>
#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "proto/convert/admin.h"
#include "proto/convert/status_details.h"
#include "proto/convert/stored_options.h"
#include "proto/convert/transitions.h"

namespace dynamem::server {

absl::StatusOr<std::unique_ptr<ExportStream>> ExportStream::Begin(SessionManager& manager,
                                                                  const SessionRef& ref) {
  absl::StatusOr<std::unique_ptr<SessionManager::ExportCursor>> cursor = manager.BeginExport(ref);
  if (!cursor.ok()) return cursor.status();
  return std::unique_ptr<ExportStream>(new ExportStream(*std::move(cursor)));
}

absl::StatusOr<bool> ExportStream::Next(v1::SessionChunk* chunk) {
  if (done_) return false;
  const std::string& state = cursor_->agent_state();
  const bool in_parts = state.size() > kAgentStatePart;
  if (!header_sent_) {
    v1::SessionHeader* header = chunk->mutable_header();
    if (absl::Status s = ToProto(cursor_->header(), header); !s.ok()) return s;
    if (in_parts) {
      header->set_agent_state_size(state.size());
    } else {
      header->set_agent_state(state);
    }
    if (header->clients_size() > static_cast<int>(kClientsPart)) {
      header->clear_clients();
      header->set_client_count(cursor_->header().clients.size());
    }
    header_sent_ = true;
    return true;
  }
  if (in_parts && state_sent_ < state.size()) {
    const size_t n = std::min(kAgentStatePart, state.size() - state_sent_);
    chunk->set_agent_state_part(state.substr(state_sent_, n));
    state_sent_ += n;
    return true;
  }
  const std::vector<ClientMark>& clients = cursor_->header().clients;
  if (clients.size() > kClientsPart && clients_sent_ < clients.size()) {
    const size_t n = std::min(kClientsPart, clients.size() - clients_sent_);
    ToProto(std::vector<ClientMark>(clients.begin() + clients_sent_,
                                    clients.begin() + clients_sent_ + n),
            chunk->mutable_clients()->mutable_clients());
    clients_sent_ += n;
    return true;
  }
  absl::StatusOr<std::vector<Transition>> batch = cursor_->Next();
  if (!batch.ok()) return batch.status();
  if (batch->empty()) {
    done_ = true;
    return false;
  }
  v1::TransitionBatch* out = chunk->mutable_transitions();
  for (const Transition& t : *batch) ToProto(t, out->add_transitions());
  return true;
}

absl::Status ImportStream::Add(v1::SessionChunk chunk) {
  ++chunks_;
  if (has_header_ == chunk.has_header()) {
    return InvalidField("header", "must be in the first chunk, and only in it");
  }
  switch (chunk.chunk_case()) {
    case v1::SessionChunk::kHeader:
      return AddHeader(chunk.header());
    case v1::SessionChunk::kAgentStatePart:
      return AddStatePart(chunk.agent_state_part());
    case v1::SessionChunk::kClients:
      return AddClients(chunk.clients());
    case v1::SessionChunk::kTransitions:
      return AddTransitions(chunk.transitions());
    case v1::SessionChunk::CHUNK_NOT_SET:
      break;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "chunk ", chunks_ - 1, " must hold transitions, clients or an agent_state_part"));
}

absl::Status ImportStream::AddHeader(const v1::SessionHeader& header) {
  if (header.agent_state_size() > 0 && !header.agent_state().empty()) {
    return InvalidField("header.agent_state_size",
                        "must be 0 when header.agent_state holds the state");
  }
  if (header.agent_state_size() > kMaxAgentStateBytes) {
    return InvalidField("header.agent_state_size",
                        absl::StrCat("must be at most 2^30, got ", header.agent_state_size()));
  }
  if (header.client_count() > 0 && header.clients_size() > 0) {
    return InvalidField("header.client_count", "must be 0 when header.clients holds the clients");
  }
  if (header.client_count() > kMaxImportClients) {
    return InvalidField("header.client_count",
                        absl::StrCat("must be at most 2^20, got ", header.client_count()));
  }
  header_ = FromProto(header);
  absl::StatusOr<SessionConfig> config = ConfigFromStoredOptions(header_.options);
  if (!config.ok()) return InField("header", config.status());
  task_ = std::make_unique<RemoteTask>(config->task);
  state_size_ = header.agent_state_size();
  client_count_ = header.client_count();
  has_header_ = true;
  return absl::OkStatus();
}

absl::Status ImportStream::AddStatePart(const std::string& part) {
  if (part.size() > kAgentStatePart) {
    return InvalidField("agent_state_part",
                        absl::StrCat("must be at most 1 MiB, got ", part.size(), " bytes"));
  }
  if (staged_ > 0 || clients_added_ > 0 || header_.agent_state.size() + part.size() > state_size_) {
    return InvalidField("agent_state_part",
                        absl::StrCat("goes beyond header.agent_state_size (", state_size_,
                                     " bytes) or comes after the clients or transitions"));
  }
  header_.agent_state += part;
  return absl::OkStatus();
}

absl::Status ImportStream::AddClients(const v1::ClientWatermarkBatch& batch) {
  const auto& clients = batch.clients();
  if (static_cast<size_t>(clients.size()) > kClientsPart) {
    return InvalidField("clients",
                        absl::StrCat("must hold at most 4096 clients, got ", clients.size()));
  }
  if (staged_ > 0 || header_.agent_state.size() < state_size_ ||
      clients_added_ + static_cast<uint64_t>(clients.size()) > client_count_) {
    return InvalidField("clients",
                        absl::StrCat("go beyond header.client_count (", client_count_,
                                     ") or come before the agent state or after transitions"));
  }
  for (const v1::ClientWatermark& mark : clients) {
    header_.clients.push_back({mark.client_id(), mark.control_step(), mark.ingest_sequence()});
  }
  clients_added_ += static_cast<uint64_t>(clients.size());
  return absl::OkStatus();
}

absl::Status ImportStream::AddTransitions(const v1::TransitionBatch& chunk) {
  if (header_.agent_state.size() < state_size_) {
    return InvalidField("transitions", absl::StrCat("came after ", header_.agent_state.size(),
                                                    " of the agent state's ", state_size_,
                                                    " bytes (header.agent_state_size)"));
  }
  if (clients_added_ < client_count_) {
    return InvalidField("transitions",
                        absl::StrCat("came after ", clients_added_, " of the ", client_count_,
                                     " clients (header.client_count)"));
  }
  const auto& transitions = chunk.transitions();
  if (staged_ + static_cast<size_t>(transitions.size()) > header_.logged_transitions) {
    return InvalidField(
        "header.logged_transitions",
        absl::StrCat("is ", header_.logged_transitions, " but the stream holds more transitions"));
  }
  std::vector<Transition> batch;
  batch.reserve(static_cast<size_t>(transitions.size()));
  for (const v1::Transition& t : transitions) batch.push_back(FromProto(t));
  if (absl::Status s = Session::CheckTransitions(*task_, batch); !s.ok()) {
    return Prefixed(absl::StrCat("chunk ", chunks_ - 1, ": "),
                    WithField(s, FieldOf(s).value_or("transitions")));
  }
  if (absl::Status s =
          manager_->CheckImportFits(header_.name, header_.options, staged_ + batch.size());
      !s.ok()) {
    return s;
  }
  Store& store = manager_->store();
  if (staging_ == 0) staging_ = store.BeginStaging();
  if (absl::Status s = store.Stage(staging_, static_cast<int64_t>(staged_), batch); !s.ok()) {
    return Prefixed(absl::StrCat("chunk ", chunks_ - 1, ": "), s);
  }
  staged_ += batch.size();
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<Session>> ImportStream::Finish() {
  if (!has_header_) return InvalidField("header", "must be the first chunk; the stream held none");
  if (header_.agent_state.size() < state_size_) {
    return InvalidField("header.agent_state_size",
                        absl::StrCat("is ", state_size_, " but the stream holds ",
                                     header_.agent_state.size(), " bytes of agent state"));
  }
  if (clients_added_ < client_count_) {
    return InvalidField(
        "header.client_count",
        absl::StrCat("is ", client_count_, " but the stream holds ", clients_added_, " clients"));
  }
  if (staging_ == 0) staging_ = manager_->store().BeginStaging();
  absl::StatusOr<std::shared_ptr<Session>> session = manager_->Import(header_, staging_, staged_);
  // A new session took the staged rows; a failed or retried import's go now.
  manager_->store().DropStaging(staging_).IgnoreError();
  staging_ = 0;
  return session;
}

ImportStream::~ImportStream() {
  // What an import that never finished staged is dropped here, or at the next start when this
  // cannot write (a full disk).
  if (staging_ != 0) manager_->store().DropStaging(staging_).IgnoreError();
}

}  // namespace dynamem::server
