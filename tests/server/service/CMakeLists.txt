# The service through its real API: starts build/bin/dynamemd.
dynamem_test(service_test E2E SOURCES service_test.cc LIBS dynamem_wire dynamem_proto)
add_dependencies(service_test dynamemd)

# Each RPC's status for a bad request, through one real daemon for the suite: one CTest test
# for the whole binary, so that its cases share that daemon rather than start one each.
add_executable(bad_request_test bad_request_test.cc)
target_link_libraries(bad_request_test PRIVATE dynamem_wire dynamem_proto GTest::gtest
  GTest::gmock GTest::gtest_main)
add_dependencies(bad_request_test dynamemd)
add_test(NAME bad_request_test COMMAND bad_request_test)
set_tests_properties(bad_request_test PROPERTIES LABELS e2e TIMEOUT 60)

# Bad requests of every kind against the real daemon, seeded (DYNAMEM_STORM_SEED): no crash, no
# wrong status, no lost data.
dynamem_test(service_storm_test E2E SOURCES service_storm_test.cc
  LIBS dynamem_wire dynamem_proto)
add_dependencies(service_storm_test dynamemd)

# The service in process: before its sessions are loaded (every call refused LOADING) and once
# they are, and its streams answered while unary calls wait on a slowed disk (FaultVfs).
dynamem_test(service_in_process_test SOURCES service_in_process_test.cc
  LIBS dynamem_server dynamem_client store_fault_vfs)

# Tokens, roles and session patterns: the token file's rules in process (every RPC through the
# real daemon over TLS is tests/client/lib/auth_test.cc).
dynamem_test(auth_rules_test SOURCES auth_rules_test.cc LIBS dynamem_server)

# The service's WorkQueue: its order, and its bounded queue (the caller runs past it).
dynamem_test(work_queue_test SOURCES work_queue_test.cc LIBS dynamem_server)

# The place SetReplica records beside the database, and the precedence against the flags.
dynamem_test(replica_record_test SOURCES replica_record_test.cc LIBS dynamem_server)

# Another client's steps and batches cutting a long plan, through the real daemon.
dynamem_test(plan_cut_test E2E SOURCES plan_cut_test.cc LIBS dynamem_wire dynamem_proto)
add_dependencies(plan_cut_test dynamemd)
