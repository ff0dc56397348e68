# Google Benchmark programs; each prints ratios against references measured in the same run.
# Held to the warnings of the code they measure (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})
# nanoflann (Debian libnanoflann-dev, header-only) is a benchmark reference only, never a
# dependency of dynamem_core.
find_path(NANOFLANN_INCLUDE_DIR nanoflann.hpp REQUIRED)
add_executable(kd_tree_bench kd_tree_bench.cc)
target_include_directories(kd_tree_bench SYSTEM PRIVATE ${NANOFLANN_INCLUDE_DIR})
target_link_libraries(kd_tree_bench PRIVATE benchmark::benchmark dynamem_core)

add_executable(llr_bench llr_bench.cc)
target_link_libraries(llr_bench PRIVATE benchmark::benchmark dynamem_core)

add_executable(agent_bench agent_bench.cc)
target_link_libraries(agent_bench PRIVATE benchmark::benchmark dynamem_core)

# Not a timing benchmark: the measurement of docs/results-learning.md "Q-iteration (Appendix C)".
add_executable(q_iteration_appendix_c q_iteration_appendix_c.cc)
target_link_libraries(q_iteration_appendix_c PRIVATE dynamem_core)

# A plain program: the store's durable append rate against a plain batched SQLite insert
# measured in the same run, and the time to read a log of 1e6 transitions back.
add_executable(store_bench store_bench.cc)
target_link_libraries(store_bench PRIVATE dynamem_store SQLite::SQLite3 absl::strings absl::time)

# A plain program: the service targets of issue #4 over gRPC loopback (Control against an echo
# ping-pong of the same server, 16 clients, durable Ingest against plain SQLite, restart with 1e6
# transitions, also of the real dynamemd), all in one run.
add_executable(service_bench service_bench.cc)
target_link_libraries(service_bench PRIVATE dynamem_server SQLite::SQLite3 absl::strings)
add_dependencies(service_bench dynamemd)

# A plain program: a Control step through the client library against real dynamemd daemons
# with tokens, TLS and mutual TLS, each beside the plaintext one in the same run.
add_executable(auth_bench auth_bench.cc)
target_link_libraries(auth_bench PRIVATE dynamem_client)
add_dependencies(auth_bench dynamemd)

# A plain program: a Control step and Ingest through HAProxy in front of 3 real dynamemd
# replicas beside the same calls direct, and 3 robots on 3 replicas beside 1 daemon.
add_executable(sharding_bench sharding_bench.cc)
target_link_libraries(sharding_bench PRIVATE dynamem_client dynamem_wire)
target_compile_definitions(sharding_bench PRIVATE DYNAMEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(sharding_bench dynamemd)
