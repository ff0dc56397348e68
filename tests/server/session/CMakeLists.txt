# Sessions over a real Store, in process (what the service tests cannot time).
dynamem_test(session_manager_test SOURCES session_manager_test.cc
  LIBS dynamem_server store_fault_vfs)

# Snapshots and restores over a real Store, in process: the budget, the counters, old files.
dynamem_test(snapshot_restore_test SOURCES snapshot_restore_test.cc
  LIBS dynamem_server SQLite::SQLite3)
