# Held to the warnings of core/ (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})
dynamem_test(checkpoint_codec_test SOURCES checkpoint_codec_test.cc LIBS dynamem_core)
