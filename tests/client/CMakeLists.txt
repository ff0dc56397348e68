# A folder per module of client/: the CLI (cli/), the library (lib/) and the lab (lab/).
add_subdirectory(cli)
add_subdirectory(lib)
add_subdirectory(lab)
