#include "proto/convert/session_calls.h"

#include "proto/convert/transitions.h"

namespace dynamem {

server::ControlStep FromProto(const v1::ControlRequest& in) {
  server::ControlStep step;
  step.step = in.step();
  step.state.assign(in.state().begin(), in.state().end());
  step.episode_start = in.episode_start();
  step.terminal = in.terminal();
  step.ending = FromProto(in.ending());
  step.truncated = in.truncated();
  step.reward = in.reward();
  step.previous_state.assign(in.previous_state().begin(), in.previous_state().end());
  step.previous_action = in.previous_action();
  return step;
}

void ToProto(const server::ControlStep& step, v1::ControlRequest* out) {
  out->set_step(step.step);
  out->mutable_state()->Assign(step.state.begin(), step.state.end());
  out->set_episode_start(step.episode_start);
  out->set_terminal(step.terminal);
  out->set_ending(ToProto(step.ending));
  out->set_truncated(step.truncated);
  out->set_reward(step.reward);
  out->mutable_previous_state()->Assign(step.previous_state.begin(), step.previous_state.end());
  out->set_previous_action(step.previous_action);
}

server::ControlAnswer FromProto(const v1::ControlResponse& in) {
  server::ControlAnswer answer;
  answer.step = in.step();
  answer.action = in.action();
  answer.model_updates = in.model_updates();
  answer.model_discarded = in.model_discarded();
  answer.durable_step = in.durable_step();
  return answer;
}

void ToProto(const server::ControlAnswer& answer, v1::ControlResponse* out) {
  out->set_step(answer.step);
  out->set_action(answer.action);
  out->set_model_updates(answer.model_updates);
  out->set_model_discarded(answer.model_discarded);
  out->set_durable_step(answer.durable_step);
}

server::ActAnswer FromProto(const v1::ActResponse& in) {
  return {in.action(), std::vector<double>(in.q_values().begin(), in.q_values().end())};
}

void ToProto(const server::ActAnswer& answer, v1::ActResponse* out) {
  out->set_action(answer.action);
  out->mutable_q_values()->Assign(answer.q_values.begin(), answer.q_values.end());
}

server::PredictQuery FromProto(const v1::PredictQuery& in) {
  return {std::vector<double>(in.state().begin(), in.state().end()), in.action()};
}

void ToProto(const server::PredictQuery& query, v1::PredictQuery* out) {
  out->mutable_state()->Assign(query.state.begin(), query.state.end());
  out->set_action(query.action);
}

std::vector<server::PredictQuery> FromProto(
    const google::protobuf::RepeatedPtrField<v1::PredictQuery>& in) {
  std::vector<server::PredictQuery> queries;
  queries.reserve(in.size());
  for (const v1::PredictQuery& q : in) queries.push_back(FromProto(q));
  return queries;
}

server::SessionStats FromProto(const v1::Stats& in) {
  server::SessionStats stats;
  stats.memory_samples = in.memory_samples();
  stats.repeats = in.repeats();
  stats.logged_transitions = in.logged_transitions();
  stats.steps = in.steps();
  stats.episodes = in.episodes();
  stats.ingested = in.ingested();
  stats.real_updates = in.real_updates();
  stats.model_updates = in.model_updates();
  stats.discarded = in.discarded();
  stats.epsilon = in.epsilon();
  stats.mean_step_us = in.mean_step_us();
  stats.max_step_us = in.max_step_us();
  stats.last_checkpoint_unix_micros = in.last_checkpoint_unix_micros();
  stats.refused_updates = in.refused_updates();
  stats.q_min = in.q_min();
  stats.q_max = in.q_max();
  stats.estimated_bytes = in.estimated_bytes();
  return stats;
}

void ToProto(const server::SessionStats& stats, v1::Stats* out) {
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

}  // namespace dynamem
