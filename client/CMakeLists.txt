# The client library, the CLI, the lab, the examples and the Python package. Held to the warnings
# of core/ (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})
add_subdirectory(lib)
add_subdirectory(cli)
add_subdirectory(lab)
add_subdirectory(examples)
add_subdirectory(python)
