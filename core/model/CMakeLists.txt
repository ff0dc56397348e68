target_sources(dynamem_core PRIVATE
  linear_fit.cc
  llr_model.cc
  student_t.cc
  transition_model.cc)
