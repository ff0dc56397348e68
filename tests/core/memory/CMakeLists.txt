dynamem_test(memory_test SOURCES memory_test.cc LIBS dynamem_core)
# The kd-tree's parts directly (kd_tree_internal.h): the dynamic tree's merge and chains, the
# rebuild rule.
dynamem_test(kd_tree_test SOURCES kd_tree_test.cc LIBS dynamem_core)
# A test per module of core/memory/, each against its reference (closed forms, a sorted list of
# every sample, BruteForceNearest).
dynamem_test(metric_test SOURCES metric_test.cc LIBS dynamem_core)
dynamem_test(sample_store_test SOURCES sample_store_test.cc LIBS dynamem_core)
dynamem_test(brute_force_test SOURCES brute_force_test.cc LIBS dynamem_core)
dynamem_test(scan_test SOURCES scan_test.cc LIBS dynamem_core)
