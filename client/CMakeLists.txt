add_subdirectory(lib)
add_subdirectory(cli)
add_subdirectory(lab)
add_subdirectory(examples)
