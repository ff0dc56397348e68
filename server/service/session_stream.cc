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
    header_sent_ = true;
    return true;
  }
  if (in_parts && state_sent_ < state.size()) {
    const size_t n = std::min(kAgentStatePart, state.size() - state_sent_);
    chunk->set_agent_state_part(state.substr(state_sent_, n));
    state_sent_ += n;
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
    case v1::SessionChunk::kHeader: {
      const v1::SessionHeader& header = chunk.header();
      if (header.agent_state_size() > 0 && !header.agent_state().empty()) {
        return InvalidField("header.agent_state_size",
                            "must be 0 when header.agent_state holds the state");
      }
      if (header.agent_state_size() > kMaxAgentStateBytes) {
        return InvalidField("header.agent_state_size",
                            absl::StrCat("must be at most 2^30, got ", header.agent_state_size()));
      }
      header_ = FromProto(header);
      absl::StatusOr<SessionConfig> config = ConfigFromStoredOptions(header_.options);
      if (!config.ok()) return InField("header", config.status());
      task_ = std::make_unique<RemoteTask>(config->task);
      state_size_ = header.agent_state_size();
      has_header_ = true;
      return absl::OkStatus();
    }
    case v1::SessionChunk::kAgentStatePart: {
      const std::string& part = chunk.agent_state_part();
      if (part.size() > kAgentStatePart) {
        return InvalidField("agent_state_part",
                            absl::StrCat("must be at most 1 MiB, got ", part.size(), " bytes"));
      }
      if (!rows_.empty() || header_.agent_state.size() + part.size() > state_size_) {
        return InvalidField("agent_state_part",
                            absl::StrCat("goes beyond header.agent_state_size (", state_size_,
                                         " bytes) or comes after the transitions"));
      }
      header_.agent_state += part;
      return absl::OkStatus();
    }
    case v1::SessionChunk::kTransitions: {
      if (header_.agent_state.size() < state_size_) {
        return InvalidField("transitions", absl::StrCat("came after ", header_.agent_state.size(),
                                                        " of the agent state's ", state_size_,
                                                        " bytes (header.agent_state_size)"));
      }
      const auto& transitions = chunk.transitions().transitions();
      if (rows_.size() + static_cast<size_t>(transitions.size()) > header_.logged_transitions) {
        return InvalidField("header.logged_transitions",
                            absl::StrCat("is ", header_.logged_transitions,
                                         " but the stream holds more transitions"));
      }
      std::vector<Transition> batch;
      batch.reserve(static_cast<size_t>(transitions.size()));
      for (const v1::Transition& t : transitions) batch.push_back(FromProto(t));
      if (absl::Status s = Session::CheckTransitions(*task_, batch); !s.ok()) {
        return Prefixed(absl::StrCat("chunk ", chunks_ - 1, ": "),
                        WithField(s, FieldOf(s).value_or("transitions")));
      }
      if (absl::Status s =
              manager_->CheckImportFits(header_.name, header_.options, rows_.size() + batch.size());
          !s.ok()) {
        return s;
      }
      rows_.insert(rows_.end(), std::make_move_iterator(batch.begin()),
                   std::make_move_iterator(batch.end()));
      return absl::OkStatus();
    }
    case v1::SessionChunk::CHUNK_NOT_SET:
      break;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("chunk ", chunks_ - 1, " must hold transitions or an agent_state_part"));
}

absl::StatusOr<std::shared_ptr<Session>> ImportStream::Finish() {
  if (!has_header_) return InvalidField("header", "must be the first chunk; the stream held none");
  if (header_.agent_state.size() < state_size_) {
    return InvalidField("header.agent_state_size",
                        absl::StrCat("is ", state_size_, " but the stream holds ",
                                     header_.agent_state.size(), " bytes of agent state"));
  }
  return manager_->Import(header_, std::move(rows_));
}

}  // namespace dynamem::server
