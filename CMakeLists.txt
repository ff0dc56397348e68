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

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(DYNAMEM_NATIVE AND NOT DYNAMEM_SANITIZE AND NOT DYNAMEM_FUZZ)
  add_compile_options(-march=native)
endif()
if(DYNAMEM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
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
