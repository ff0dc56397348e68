dynamem_test(memory_test SOURCES memory_test.cc LIBS dynamem_core)
