# Sessions over a real Store, in process (what the service tests cannot time).
dynamem_test(session_manager_test SOURCES session_manager_test.cc
  LIBS dynamem_server store_fault_vfs)

# Snapshots and restores over a real Store, in process: the budget, the counters, old files.
dynamem_test(snapshot_restore_test SOURCES snapshot_restore_test.cc
  LIBS dynamem_server SQLite::SQLite3)

# ImportSession's stream in process: staging, the clients' chunks, a compacted export's import.
dynamem_test(import_test SOURCES import_test.cc LIBS dynamem_server SQLite::SQLite3)
