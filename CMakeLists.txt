cmake_minimum_required(VERSION 3.25)
project(dynamem VERSION 0.1.0 LANGUAGES CXX)

# Every executable (dynamemd, dynamem, tests, benchmarks) lands in build/bin/.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DYNAMEM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DYNAMEM_NATIVE "Optimize for the build machine (-march=native)" ON)
option(DYNAMEM_BUILD_TESTS "Build the GoogleTest suite" ON)
option(DYNAMEM_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
# libFuzzer targets (tests/fuzz): the libraries are instrumented for coverage, ASan and UBSan,
# and only the fuzz targets link libFuzzer. Clang only.
option(DYNAMEM_FUZZ "Build the libFuzzer targets of tests/fuzz (clang)" OFF)
# ThreadSanitizer (deploy/test.sh's clang pass); not together with DYNAMEM_SANITIZE or DYNAMEM_FUZZ.
option(DYNAMEM_TSAN "Build with ThreadSanitizer" OFF)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# What core/ and its tests are held to on top (errors there; system headers are exempt): no
# shadowed names, virtual destructors where there are virtual functions, C++ casts, no hidden
# overloads, annotated fallthrough, no cast dropping const, declared non-static functions.
set(DYNAMEM_STRICT_WARNINGS -Werror -Wshadow -Wnon-virtual-dtor -Wold-style-cast
    -Woverloaded-virtual -Wimplicit-fallthrough -Wcast-qual -Wmissing-declarations)
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  # Clang checks the ABSL_GUARDED_BY / ABSL_EXCLUSIVE_LOCKS_REQUIRED annotations (GCC ignores
  # them); a broken one fails the build. System headers (Abseil, gRPC) are not checked.
  add_compile_options(-Wthread-safety -Werror=thread-safety)
endif()
if(DYNAMEM_NATIVE AND NOT DYNAMEM_SANITIZE AND NOT DYNAMEM_FUZZ AND NOT DYNAMEM_TSAN)
  add_compile_options(-march=native)
endif()
if(DYNAMEM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(DYNAMEM_TSAN)
  if(DYNAMEM_SANITIZE OR DYNAMEM_FUZZ)
    message(FATAL_ERROR "DYNAMEM_TSAN cannot be combined with DYNAMEM_SANITIZE or DYNAMEM_FUZZ")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
if(DYNAMEM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DYNAMEM_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++)")
  endif()
  # -UNDEBUG: the internal invariants' asserts stay on whatever the build type.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined -UNDEBUG)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(Boost 1.74 REQUIRED)  # header-only Boost.Math
find_package(Threads REQUIRED)
find_package(SQLite3 REQUIRED)  # server/store: SQLite::SQLite3
find_package(Protobuf 3.21 REQUIRED)  # the API's messages (proto/)
find_package(gRPC CONFIG REQUIRED)    # the service (server/, client/)
find_package(nlohmann_json 3.11 REQUIRED)  # the CLI's --json output (client/cli/)

if(DYNAMEM_TSAN)
  # Debian's Abseil is not instrumented: its locks are shown to ThreadSanitizer by a library
  # that every target links ahead of Abseil (cmake/tsan_absl_sync.cc says how).
  add_library(dynamem_tsan_absl_sync SHARED cmake/tsan_absl_sync.cc)
  target_link_libraries(dynamem_tsan_absl_sync PRIVATE absl::synchronization ${CMAKE_DL_LIBS})
  # It defines absl::Mutex's functions, which the lock annotations of their declarations
  # describe but do not fit.
  target_compile_options(dynamem_tsan_absl_sync PRIVATE -Wno-thread-safety)
  link_libraries($<BUILD_INTERFACE:dynamem_tsan_absl_sync>)
endif()

# Include paths are from the repository root: #include "core/model/llr_model.h".
include_directories(${PROJECT_SOURCE_DIR})

add_subdirectory(core)
add_subdirectory(server)
add_subdirectory(proto)
add_subdirectory(client)

if(DYNAMEM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
if(DYNAMEM_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(DYNAMEM_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
include(cmake/install.cmake)
