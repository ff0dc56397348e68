# dynamem_lab: the `dynamem lab` experiments, and the plot script they run, copied next to the
# binary (build/bin/dynamem_plot.py) where LabOutput::Plot looks for it.
add_library(dynamem_lab STATIC
  lab_commands.cc
  lab_output.cc
  llr_1d.cc
  memory_study.cc
  model_study.cc
  pendulum.cc
  pendulum_grid.cc
  pendulum_probe.cc
  two_link.cc)
target_link_libraries(dynamem_lab PUBLIC dynamem_cli_support dynamem_core)

configure_file(dynamem_plot.py ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/dynamem_plot.py COPYONLY)
