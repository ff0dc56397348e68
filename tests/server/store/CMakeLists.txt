# server/store: the SQLite store on real files. FaultVfs (store_fault_vfs.h) fails writes on
# demand, for these tests and the session tests; the tests link SQLite itself to inspect and
# damage the file.
add_library(store_fault_vfs STATIC store_fault_vfs.cc)
target_link_libraries(store_fault_vfs PUBLIC SQLite::SQLite3)
dynamem_test(store_test SOURCES store_test.cc LIBS dynamem_store store_fault_vfs)
# The store gives freed pages back: the file shrinks after a delete or a compaction.
dynamem_test(store_vacuum_test SOURCES store_vacuum_test.cc LIBS dynamem_store SQLite::SQLite3)
