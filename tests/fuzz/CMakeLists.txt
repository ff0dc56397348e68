# libFuzzer targets (DYNAMEM_FUZZ, clang): each reads arbitrary bytes into one of dynamem's
# parsers or operation sequences and aborts on a crash, a sanitizer report or a broken
# invariant. Seeds are in corpus/<target>/ (written by fuzz_corpus); deploy/fuzz.sh runs them.
function(dynamem_fuzz name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

dynamem_fuzz(session_file_fuzz SOURCES session_file_fuzz.cc LIBS dynamem_client)
dynamem_fuzz(checkpoint_fuzz SOURCES checkpoint_fuzz.cc LIBS dynamem_core)
dynamem_fuzz(csv_fuzz SOURCES csv_fuzz.cc LIBS dynamem_cli_support)
dynamem_fuzz(memory_fuzz SOURCES memory_fuzz.cc LIBS dynamem_core)
dynamem_fuzz(session_fuzz SOURCES session_fuzz.cc LIBS dynamem_server)

# Writes the seed corpora (a plain program: real export files, agent checkpoints, CSV tables,
# operation sequences, request sequences).
add_executable(fuzz_corpus fuzz_corpus.cc)
target_link_libraries(fuzz_corpus PRIVATE dynamem_server dynamem_client dynamem_cli_support)
