target_sources(dynamem_core PRIVATE validate.cc)
