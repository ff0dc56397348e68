#include "proto/convert/admin.h"

#include <string>

namespace dynamem {
namespace {

absl::Status ParseOptions(const std::string& bytes, v1::SessionOptions* out) {
  if (out->ParseFromString(bytes)) return absl::OkStatus();
  return absl::DataLossError("the options do not parse as dynamem.v1.SessionOptions");
}

}  // namespace

server::SessionRef FromProto(const v1::SessionRef& in) {
  switch (in.ref_case()) {
    case v1::SessionRef::kName:
      return server::SessionRef::Named(in.name());
    case v1::SessionRef::kId:
      return server::SessionRef::WithId(in.id());
    default:
      return server::SessionRef();
  }
}

void ToProto(const server::SessionRef& ref, v1::SessionRef* out) {
  switch (ref.by) {
    case server::SessionRef::By::kName:
      out->set_name(ref.name);
      return;
    case server::SessionRef::By::kId:
      out->set_id(ref.id);
      return;
    case server::SessionRef::By::kNothing:
      out->clear_ref();
      return;
  }
}

server::SessionInfo FromProto(const v1::Session& in) {
  return {in.id(), in.name(), in.options().SerializeAsString(), in.created_unix_micros()};
}

absl::Status ToProto(const server::SessionInfo& session, v1::Session* out) {
  out->set_id(session.id);
  out->set_name(session.name);
  out->set_created_unix_micros(session.created_unix_micros);
  return ParseOptions(session.options, out->mutable_options());
}

void ToProto(const server::QuarantinedSession& session, v1::Session* out) {
  out->set_id(static_cast<uint64_t>(session.id));
  out->set_name(session.name);
  out->mutable_quarantine()->set_finding(std::string(session.finding.message()));
}

server::NewSession FromProto(const v1::CreateSessionRequest& in) {
  return {in.name(), in.options().SerializeAsString(), in.request_id()};
}

absl::Status ToProto(const server::NewSession& session, v1::CreateSessionRequest* out) {
  out->set_name(session.name);
  out->set_request_id(session.request_id);
  return ParseOptions(session.options, out->mutable_options());
}

std::vector<server::ClientMark> FromProto(
    const google::protobuf::RepeatedPtrField<v1::ClientWatermark>& in) {
  std::vector<server::ClientMark> marks;
  marks.reserve(in.size());
  for (const v1::ClientWatermark& m : in) {
    marks.push_back({m.client_id(), m.control_step(), m.ingest_sequence()});
  }
  return marks;
}

void ToProto(const std::vector<server::ClientMark>& marks,
             google::protobuf::RepeatedPtrField<v1::ClientWatermark>* out) {
  out->Clear();
  for (const server::ClientMark& m : marks) {
    v1::ClientWatermark* mark = out->Add();
    mark->set_client_id(m.client_id);
    mark->set_control_step(m.control_step);
    mark->set_ingest_sequence(m.ingest_sequence);
  }
}

server::SnapshotInfo FromProto(const v1::Snapshot& in) {
  return {in.id(), in.name(), in.session_name(), in.logged_transitions(), in.created_unix_micros()};
}

void ToProto(const server::SnapshotInfo& snapshot, v1::Snapshot* out) {
  out->set_id(snapshot.id);
  out->set_name(snapshot.name);
  out->set_session_name(snapshot.session_name);
  out->set_logged_transitions(snapshot.logged_transitions);
  out->set_created_unix_micros(snapshot.created_unix_micros);
}

server::NewSnapshot FromProto(const v1::CreateSnapshotRequest& in) {
  return {FromProto(in.session()), in.name(), in.request_id()};
}

void ToProto(const server::NewSnapshot& snapshot, v1::CreateSnapshotRequest* out) {
  ToProto(snapshot.session, out->mutable_session());
  out->set_name(snapshot.name);
  out->set_request_id(snapshot.request_id);
}

server::SnapshotRestore FromProto(const v1::RestoreSnapshotRequest& in) {
  server::SnapshotRestore restore;
  restore.snapshot = in.snapshot();
  restore.request_id = in.request_id();
  switch (in.target_case()) {
    case v1::RestoreSnapshotRequest::kNewSession:
      restore.target = server::SnapshotRestore::Target::kNewSession;
      restore.new_session = in.new_session();
      break;
    case v1::RestoreSnapshotRequest::kReplace:
      restore.target = server::SnapshotRestore::Target::kReplace;
      restore.replace = FromProto(in.replace());
      break;
    default:
      break;
  }
  return restore;
}

void ToProto(const server::SnapshotRestore& restore, v1::RestoreSnapshotRequest* out) {
  out->set_snapshot(restore.snapshot);
  out->set_request_id(restore.request_id);
  switch (restore.target) {
    case server::SnapshotRestore::Target::kNewSession:
      out->set_new_session(restore.new_session);
      return;
    case server::SnapshotRestore::Target::kReplace:
      ToProto(restore.replace, out->mutable_replace());
      return;
    case server::SnapshotRestore::Target::kNothing:
      out->clear_target();
      return;
  }
}

server::SessionHeader FromProto(const v1::SessionHeader& in) {
  server::SessionHeader header;
  header.format_version = in.format_version();
  header.name = in.name();
  header.options = in.options().SerializeAsString();
  header.agent_state = in.agent_state();
  header.logged_transitions = in.logged_transitions();
  header.clients = FromProto(in.clients());
  header.request_id = in.request_id();
  header.compacted_repeats = in.compacted_repeats();
  if (in.has_compacted_reward_min()) header.compacted_reward_min = in.compacted_reward_min();
  if (in.has_compacted_reward_max()) header.compacted_reward_max = in.compacted_reward_max();
  header.repeated_transitions.assign(in.repeated_transitions().begin(),
                                     in.repeated_transitions().end());
  return header;
}

absl::Status ToProto(const server::SessionHeader& header, v1::SessionHeader* out) {
  out->set_format_version(header.format_version);
  out->set_name(header.name);
  out->set_agent_state(header.agent_state);
  out->set_logged_transitions(header.logged_transitions);
  ToProto(header.clients, out->mutable_clients());
  out->set_request_id(header.request_id);
  out->set_compacted_repeats(header.compacted_repeats);
  if (header.compacted_reward_min <= header.compacted_reward_max) {
    out->set_compacted_reward_min(header.compacted_reward_min);
    out->set_compacted_reward_max(header.compacted_reward_max);
  }
  out->mutable_repeated_transitions()->Assign(header.repeated_transitions.begin(),
                                              header.repeated_transitions.end());
  return ParseOptions(header.options, out->mutable_options());
}

}  // namespace dynamem
