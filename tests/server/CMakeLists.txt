# A folder per module of server/ (store, session, service, ops), and daemon/ for what only
# dynamemd as a whole does (server/dynamemd.cc puts the modules together): its --check mode and
# quarantine at start, the limits its flags set, its load. None of these links client/ code:
# the end-to-end tests through the client library are tests/client/lib/.
add_subdirectory(store)
add_subdirectory(session)
add_subdirectory(service)
add_subdirectory(ops)
add_subdirectory(daemon)
