// The linear scan and the K-NN kernel it is built from, against BruteForceNearest: the same
// neighbours with bit-identical distances for every norm, with and without periods, for each
// dimension the kernels are compiled for and one read at run time, for K in the sorted and in the
// heap regime, and over free slots that still hold an erased sample's values.
#include "core/memory/scan.h"

#include <cstdint>
#include <random>
#include <vector>

#include "core/memory/brute_force.h"
#include "core/memory/knn_kernel.h"
#include "core/memory/metric.h"
#include "core/memory/sample_store.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

struct Case {
  Norm norm;
  bool periodic;
  int dim;
};

class ScanTest : public ::testing::TestWithParam<Case> {};

TEST_P(ScanTest, AnswersAsBruteForceDoes) {
  const Case c = GetParam();
  std::mt19937_64 rng(static_cast<uint64_t>(c.dim) * 31 + static_cast<uint64_t>(c.norm));
  MetricOptions options;
  options.norm = c.norm;
  std::uniform_real_distribution<double> scale(0.25, 4.0);
  for (int i = 0; i < c.dim; ++i) {
    options.scales.push_back(scale(rng));
    if (c.periodic) options.periods.push_back(i % 2 == 0 ? 2.0 : 0.0);
  }
  ASSERT_TRUE(options.Validate(c.dim).ok());
  const CompiledMetric metric(options, c.dim);
  SampleStore store(c.dim, 1);
  std::uniform_int_distribution<int> grid(-8, 8);  // ties are common on a grid
  std::vector<double> x(static_cast<size_t>(c.dim));
  // More than one block of 4096 slots, with erased and released slots between live ones.
  for (int n = 0; n < 5000; ++n) {
    for (double& v : x) v = grid(rng) * 0.125;
    const double out = n;
    store.Insert(store.next_id(), x.data(), &out);
    if (n % 7 == 3 && store.Find(static_cast<SampleId>(n - 1)) != kNoSlot) {
      store.Erase(static_cast<SampleId>(n - 1));
    }
    if (n % 11 == 5) store.Release(store.Erase(static_cast<SampleId>(n)));
  }
  for (int q = 0; q < 25; ++q) {
    for (double& v : x) v = grid(rng) * 0.125 + (q % 2) * 0.06;
    for (int k : {1, 4, 32, 33, 200}) {
      std::vector<Neighbor> expected;
      std::vector<Neighbor> got;
      BruteForceNearest(store, options, x.data(), k, &expected);
      ScanNearest(store, metric, x.data(), k, &got);
      ASSERT_EQ(got.size(), expected.size());
      for (size_t i = 0; i < got.size(); ++i) {
        ASSERT_EQ(got[i].id, expected[i].id) << "k " << k << " rank " << i;
        ASSERT_EQ(got[i].distance, expected[i].distance);  // bit-identical, not near
        EXPECT_EQ(got[i].input, expected[i].input);
        EXPECT_EQ(got[i].output, expected[i].output);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(NormsAndDimensions, ScanTest,
                         ::testing::Values(Case{Norm::kL1, false, 1}, Case{Norm::kL1, true, 2},
                                           Case{Norm::kL1, false, 4}, Case{Norm::kL2, false, 3},
                                           Case{Norm::kL2, true, 5}, Case{Norm::kLinf, false, 6},
                                           Case{Norm::kLinf, true, 8}, Case{Norm::kL1, false, 9},
                                           Case{Norm::kL2, true, 12}, Case{Norm::kLinf, false, 13}),
                         [](const ::testing::TestParamInfo<Case>& param) {
                           return std::string(NormName(param.param.norm)) +
                                  (param.param.periodic ? "_periodic_" : "_") +
                                  std::to_string(param.param.dim);
                         });

TEST(CompiledMetricTest, FillsEveryDefault) {
  const CompiledMetric plain(MetricOptions{}, 3);
  EXPECT_EQ(plain.scales, std::vector<double>(3, 1.0));
  EXPECT_EQ(plain.periods, std::vector<double>(3, 0.0));
  EXPECT_FALSE(plain.periodic);
  MetricOptions options;
  options.periods = {0.0, 6.0, 0.0};
  const CompiledMetric periodic(options, 3);
  EXPECT_TRUE(periodic.periodic);
  EXPECT_EQ(periodic.periods, options.periods);
}

TEST(KnnSetTest, KeepsTheKBestInBothRegimesWithTiesToTheSmallerId) {
  SampleStore store(1, 1);
  const double x = 0.0;
  for (int i = 0; i < 100; ++i) store.Insert(store.next_id(), &x, &x);
  for (int k : {3, KnnSet<Norm::kL1>::kMaxSorted, KnnSet<Norm::kL1>::kMaxSorted + 1, 60}) {
    KnnSet<Norm::kL1> set(store, k);
    // Slots offered from the largest id down, distances (id % 5): many ties.
    for (int s = 99; s >= 0; --s) set.Offer(s % 5, static_cast<Slot>(s));
    std::vector<Neighbor> got;
    set.Extract(&got);
    ASSERT_EQ(static_cast<int>(got.size()), k);
    std::vector<SampleId> expected;
    for (int d = 0; d < 5 && static_cast<int>(expected.size()) < k; ++d) {
      for (int id = d; id < 100 && static_cast<int>(expected.size()) < k; id += 5) {
        expected.push_back(static_cast<SampleId>(id));
      }
    }
    for (int i = 0; i < k; ++i) {
      EXPECT_EQ(got[static_cast<size_t>(i)].id, expected[static_cast<size_t>(i)]) << "k " << k;
      EXPECT_EQ(got[static_cast<size_t>(i)].distance,
                static_cast<double>(expected[static_cast<size_t>(i)] % 5));
    }
  }
}

}  // namespace
}  // namespace dynamem
