// BruteForceNearest, the reference of every other search, against the plainest possible answer:
// every live sample's distance written out per norm, sorted by (distance, id), cut at K.
#include "core/memory/brute_force.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "core/memory/metric.h"
#include "core/memory/sample_store.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

struct Expected {
  SampleId id;
  double distance;
};

// The closed form of each norm, without AxisDistance's period shortcut (periods are not used).
double PlainDistance(Norm norm, const std::vector<double>& scales, const double* a, const double* b,
                     int dim) {
  double sum = 0.0;
  double max = 0.0;
  double squares = 0.0;
  for (int i = 0; i < dim; ++i) {
    const double d = scales[static_cast<size_t>(i)] * std::fabs(a[i] - b[i]);
    sum += d;
    squares += d * d;
    max = std::max(max, d);
  }
  return norm == Norm::kL1 ? sum : norm == Norm::kL2 ? std::sqrt(squares) : max;
}

TEST(BruteForceNearestTest, MatchesSortingEveryLiveSample) {
  std::mt19937_64 rng(5);
  for (Norm norm : {Norm::kL1, Norm::kL2, Norm::kLinf}) {
    for (int dim : {1, 3, 7}) {
      SampleStore store(dim, 1);
      MetricOptions metric;
      metric.norm = norm;
      std::uniform_real_distribution<double> scale(0.5, 2.0);
      for (int i = 0; i < dim; ++i) metric.scales.push_back(scale(rng));
      // Values on a coarse grid, so that equal distances (ties) are common.
      std::uniform_int_distribution<int> grid(-4, 4);
      std::vector<double> x(static_cast<size_t>(dim));
      for (int n = 0; n < 400; ++n) {
        for (double& v : x) v = grid(rng) * 0.25;
        const double out = n;
        store.Insert(store.next_id(), x.data(), &out);
      }
      for (SampleId id = 0; id < 400; id += 3) store.Erase(id);  // erased samples never answer
      for (int q = 0; q < 20; ++q) {
        for (double& v : x) v = grid(rng) * 0.25;
        std::vector<Expected> all;
        store.ForEachById([&](Slot s) {
          all.push_back(
              {store.id(s), PlainDistance(norm, metric.scales, x.data(), store.input(s), dim)});
        });
        std::sort(all.begin(), all.end(), [](const Expected& a, const Expected& b) {
          return a.distance < b.distance || (a.distance == b.distance && a.id < b.id);
        });
        for (int k : {1, 5, 40, 1000}) {
          std::vector<Neighbor> got;
          BruteForceNearest(store, metric, x.data(), k, &got);
          ASSERT_EQ(got.size(), std::min<size_t>(static_cast<size_t>(k), all.size()));
          for (size_t i = 0; i < got.size(); ++i) {
            ASSERT_EQ(got[i].id, all[i].id) << NormName(norm) << " dim " << dim << " k " << k;
            EXPECT_NEAR(got[i].distance, all[i].distance, 1e-12);
            EXPECT_EQ(got[i].output[0], static_cast<double>(got[i].id));
            EXPECT_EQ(got[i].input, store.input(store.Find(got[i].id)));
          }
        }
      }
    }
  }
}

TEST(BruteForceNearestTest, NoNeighboursForZeroKOrAnEmptyStore) {
  SampleStore store(1, 1);
  const double x = 1.0;
  std::vector<Neighbor> got = {{0, 0.0, nullptr, nullptr}};
  BruteForceNearest(store, MetricOptions{}, &x, 3, &got);
  EXPECT_TRUE(got.empty());
  store.Insert(0, &x, &x);
  BruteForceNearest(store, MetricOptions{}, &x, 0, &got);
  EXPECT_TRUE(got.empty());
}

TEST(NeighborLessTest, NearerFirstThenTheSmallerId) {
  EXPECT_TRUE(NeighborLess({5, 1.0, nullptr, nullptr}, {2, 2.0, nullptr, nullptr}));
  EXPECT_TRUE(NeighborLess({2, 1.0, nullptr, nullptr}, {5, 1.0, nullptr, nullptr}));
  EXPECT_FALSE(NeighborLess({5, 1.0, nullptr, nullptr}, {2, 1.0, nullptr, nullptr}));
  EXPECT_FALSE(NeighborLess({2, 1.0, nullptr, nullptr}, {2, 1.0, nullptr, nullptr}));
}

}  // namespace
}  // namespace dynamem
