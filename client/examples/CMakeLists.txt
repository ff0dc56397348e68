# A user's robot loop over the client library (build/bin/robot_loop_example).
add_executable(robot_loop_example robot_loop.cc)
target_link_libraries(robot_loop_example PRIVATE dynamem_cli_commands dynamem_client)
