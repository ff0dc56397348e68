# Sessions over a real Store, in process (what the service tests cannot time).
dynamem_test(session_manager_test SOURCES session_manager_test.cc
  LIBS dynamem_server store_fault_vfs)
