# --check, quarantine, RepairSession and the export chunks' checksums through dynamemd.
dynamem_test(integrity_daemon_test E2E SOURCES integrity_daemon_test.cc
  LIBS dynamem_client dynamem_wire dynamem_proto SQLite::SQLite3)
add_dependencies(integrity_daemon_test dynamemd)

# The daemon's limits (the database file, sessions, allocation failure, messages, streams,
# planning time) through the real daemon.
dynamem_test(limits_test E2E SOURCES limits_test.cc LIBS dynamem_client dynamem_wire dynamem_proto)
add_dependencies(limits_test dynamemd)

# A bounded load through the real daemon: Control loops at 100 Hz, Ingest, Predict, snapshots,
# idle streams and an abusive client; p50/p99 per RPC and the RSS printed. Short by default;
# DYNAMEM_LOAD_CLIENTS / DYNAMEM_LOAD_IDLE_STREAMS / DYNAMEM_LOAD_SECONDS for the full size.
dynamem_test(load_test E2E SOURCES load_test.cc
  LIBS dynamem_core dynamem_wire dynamem_proto)
add_dependencies(load_test dynamemd)

# Quarantined sessions in ListSessions and `dynamem sessions`, through dynamemd.
dynamem_test(quarantine_listing_test E2E SOURCES quarantine_listing_test.cc
  LIBS dynamem_client dynamem_wire dynamem_proto SQLite::SQLite3)
target_compile_definitions(quarantine_listing_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(quarantine_listing_test dynamemd dynamem)

# An import SIGKILLed or cancelled mid-stream through dynamemd: no session, no staged rows.
dynamem_test(import_daemon_test E2E SOURCES import_daemon_test.cc
  LIBS dynamem_client dynamem_wire dynamem_proto SQLite::SQLite3)
add_dependencies(import_daemon_test dynamemd)

# A session's default and maximum capacity through the real daemon (--default_capacity,
# --max_capacity).
dynamem_test(capacity_test E2E SOURCES capacity_test.cc LIBS dynamem_client dynamem_wire dynamem_proto)
add_dependencies(capacity_test dynamemd)
