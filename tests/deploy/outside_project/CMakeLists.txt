# A project of its own that uses an installed dynamem (tests/deploy/install_test.sh): the client
# through find_package, and the core library beside it.
cmake_minimum_required(VERSION 3.25)
project(uses_dynamem LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(dynamem 0.1 CONFIG REQUIRED)
add_executable(uses_dynamem main.cc)
target_link_libraries(uses_dynamem PRIVATE dynamem::client dynamem::core)
