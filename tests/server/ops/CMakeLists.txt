# The event log's rate limit on a fake clock (the daemon's refusals through it: the ops test).
dynamem_test(log_limiter_test SOURCES log_limiter_test.cc LIBS dynamem_ops)

# The daemon's operations side (ops_test.py): the metrics endpoint checked by promtool (Debian's
# prometheus; the test skips without it) and the event log, through the real dynamemd and the
# Python client.
add_test(NAME ops
  COMMAND /usr/bin/python3 -m unittest -v ops_test
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(ops PROPERTIES
  TIMEOUT 120
  LABELS "e2e;python"
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python:${PROJECT_SOURCE_DIR}/client/python/tests;DYNAMEM_BIN=${PROJECT_BINARY_DIR}/bin")
