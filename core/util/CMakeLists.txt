target_sources(dynamem_core PRIVATE checkpoint_codec.cc validate.cc)
