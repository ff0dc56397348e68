#include "server/service/session_proto.h"

#include "server/session/transition_proto.h"

namespace dynamem::server {

ControlStep FromProto(const v1::ControlRequest& request) {
  ControlStep step;
  step.step = request.step();
  step.state.assign(request.state().begin(), request.state().end());
  step.episode_start = request.episode_start();
  step.terminal = request.terminal();
  step.truncated = request.truncated();
  step.reward = request.reward();
  step.previous_state.assign(request.previous_state().begin(), request.previous_state().end());
  step.previous_action = request.previous_action();
  return step;
}

void ToProto(const ControlAnswer& answer, v1::ControlResponse* out) {
  out->set_step(answer.step);
  out->set_action(answer.action);
  out->set_model_updates(answer.model_updates);
  out->set_model_discarded(answer.model_discarded);
  out->set_durable_step(answer.durable_step);
}

std::vector<Transition> FromProto(const v1::IngestRequest& request) {
  std::vector<Transition> rows;
  rows.reserve(request.transitions_size());
  for (const v1::Transition& t : request.transitions()) rows.push_back(FromProto(t));
  return rows;
}

std::vector<PredictQuery> FromProto(const v1::PredictRequest& request) {
  std::vector<PredictQuery> queries;
  queries.reserve(request.queries_size());
  for (const v1::PredictQuery& q : request.queries()) {
    queries.push_back({std::vector<double>(q.state().begin(), q.state().end()), q.action()});
  }
  return queries;
}

void ToProto(const ActAnswer& answer, v1::ActResponse* out) {
  out->set_action(answer.action);
  out->mutable_q_values()->Assign(answer.q_values.begin(), answer.q_values.end());
}

void ToProto(const SessionStats& stats, v1::Stats* out) {
  out->set_memory_samples(stats.memory_samples);
  out->set_repeats(stats.repeats);
  out->set_logged_transitions(stats.logged_transitions);
  out->set_steps(stats.steps);
  out->set_episodes(stats.episodes);
  out->set_ingested(stats.ingested);
  out->set_real_updates(stats.real_updates);
  out->set_model_updates(stats.model_updates);
  out->set_discarded(stats.discarded);
  out->set_epsilon(stats.epsilon);
  out->set_mean_step_us(stats.mean_step_us);
  out->set_max_step_us(stats.max_step_us);
  out->set_last_checkpoint_unix_micros(stats.last_checkpoint_unix_micros);
  out->set_refused_updates(stats.refused_updates);
  out->set_q_min(stats.q_min);
  out->set_q_max(stats.q_max);
  out->set_diverged(stats.refused_updates > 0);
  out->set_estimated_bytes(stats.estimated_bytes);
}

v1::Session ToProto(const Session& session) {
  v1::Session out;
  out.set_id(static_cast<uint64_t>(session.id()));
  out.set_name(session.name());
  *out.mutable_options() = session.options();
  out.set_created_unix_micros(session.created_unix_micros());
  return out;
}

}  // namespace dynamem::server
