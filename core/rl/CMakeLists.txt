target_sources(dynamem_core PRIVATE
  environment.cc
  epsilon_greedy.cc
  exact_model.cc
  planning_budget.cc
  runner.cc
  task.cc
  td_agent.cc
  tile_coded_q.cc)
