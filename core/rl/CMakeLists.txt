target_sources(dynamem_core PRIVATE
  agent_factory.cc
  box_task.cc
  dyna_agent.cc
  environment.cc
  epsilon_greedy.cc
  exact_model.cc
  learned_model.cc
  look_ahead_dyna_agent.cc
  model_based_agent.cc
  planning_budget.cc
  prioritized_sweeping_agent.cc
  q_iteration.cc
  remote_task.cc
  runner.cc
  session_defaults.cc
  sweep_queue.cc
  task.cc
  td_agent.cc
  tile_coded_q.cc)
# The agents' checkpoint hooks (AnyInvocable) and the sweep queue's restore (flat_hash_set).
target_link_libraries(dynamem_core PUBLIC absl::any_invocable absl::flat_hash_set)
