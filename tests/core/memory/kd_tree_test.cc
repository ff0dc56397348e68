// The kd-tree's own rules, checked directly: the dynamic tree's leaf merge and chains
// (kd_tree_internal.h's DynamicTree), the rebuild rule (NeedsRebuild) at its boundaries, and
// KdTree rebuilding a chained dynamic tree, whose answers stay BruteForceNearest's.
#include "core/memory/kd_tree.h"

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

#include "core/memory/brute_force.h"
#include "core/memory/kd_tree_internal.h"
#include "core/memory/knn_kernel.h"
#include "core/memory/metric.h"
#include "core/memory/sample_store.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using kd_tree_internal::DynamicTree;
using kd_tree_internal::kDynLeafSize;
using kd_tree_internal::kMergeAtMost;
using kd_tree_internal::NeedsRebuild;

// A 1-d store and metric (L1, unscaled) with the samples x = values[i] under ids 0, 1, ...
struct Line {
  explicit Line(const std::vector<double>& values) : store(1, 1), metric(MetricOptions{}, 1) {
    for (double x : values) {
      slots.push_back(store.Insert(store.next_id(), &x, &x));
    }
  }
  SampleStore store;
  CompiledMetric metric;
  std::vector<Slot> slots;
};

// The slots a dynamic tree's leaf record chain holds, from its first record on.
int ChainCount(const DynamicTree& tree, int32_t leaf) {
  int n = 0;
  for (; leaf >= 0; leaf = tree.leaves()[leaf].next) n += tree.leaves()[leaf].count();
  return n;
}

TEST(DynamicTreeTest, FullLeafSplitsAtTheMedianAndSiblingsMergeAtEighteen) {
  std::vector<double> values;
  for (int i = 0; i <= kDynLeafSize; ++i) values.push_back(i);
  Line line(values);
  DynamicTree tree(line.metric);
  for (int i = 0; i < kDynLeafSize; ++i) tree.Insert(line.store, line.metric, line.slots[i]);
  ASSERT_LT(tree.root(), 0) << "20 slots fit one leaf";
  tree.Insert(line.store, line.metric, line.slots[kDynLeafSize]);
  ASSERT_GE(tree.root(), 0) << "the 21st splits it";
  const DynamicTree::Node& node = tree.nodes()[tree.root()];
  ASSERT_LT(node.left, 0);
  ASSERT_LT(node.right, 0);
  EXPECT_EQ(ChainCount(tree, ~node.left), 10);  // 0..9 below the median 10
  EXPECT_EQ(ChainCount(tree, ~node.right), 11);
  EXPECT_EQ(node.divlow, 9.0f);
  EXPECT_EQ(node.divhigh, 10.0f);

  // Removing from the left leaf: the siblings stay apart while they hold more than 18 slots.
  static_assert(kDynLeafSize + 1 - 3 == kMergeAtMost);
  tree.Erase(line.store, line.slots[0]);
  tree.Erase(line.store, line.slots[1]);
  ASSERT_GE(tree.root(), 0) << "19 slots stay in two leaves";
  tree.Erase(line.store, line.slots[2]);
  ASSERT_LT(tree.root(), 0) << "18 in all: one leaf in the node's place";
  EXPECT_EQ(ChainCount(tree, ~tree.root()), kMergeAtMost);
  EXPECT_EQ(tree.size(), size_t{kMergeAtMost});
  EXPECT_EQ(tree.chained(), 0u);
}

TEST(DynamicTreeTest, IdenticalPointsChainAndTheChainShrinksFromItsEnd) {
  const int n = 2 * kDynLeafSize + 5;
  Line line(std::vector<double>(n, 0.5));
  DynamicTree tree(line.metric);
  for (Slot s : line.slots) tree.Insert(line.store, line.metric, s);
  ASSERT_LT(tree.root(), 0) << "coinciding points never split";
  EXPECT_EQ(ChainCount(tree, ~tree.root()), n);
  EXPECT_EQ(tree.chained(), size_t{n - kDynLeafSize}) << "slots after the chain's first record";
  for (int i = 0; i < 5; ++i) tree.Erase(line.store, line.slots[i]);
  EXPECT_EQ(tree.chained(), size_t{kDynLeafSize});
  EXPECT_EQ(ChainCount(tree, ~tree.root()), n - 5);
  for (int i = 5; i < n - 1; ++i) tree.Erase(line.store, line.slots[i]);
  EXPECT_EQ(tree.chained(), 0u);
  EXPECT_EQ(tree.size(), 1u);
}

TEST(NeedsRebuildTest, TombstonesAboveAQuarterOfTheLiveSamplesAndAbove32) {
  EXPECT_FALSE(NeedsRebuild(1000, 250, 0, 0));
  EXPECT_TRUE(NeedsRebuild(1000, 251, 0, 0));
  EXPECT_FALSE(NeedsRebuild(100, 32, 0, 0)) << "32 tombstones never rebuild";
  EXPECT_TRUE(NeedsRebuild(100, 33, 0, 0));
}

TEST(NeedsRebuildTest, ChainsAboveASixteenthInADynamicTreeOfHalfTheSamples) {
  EXPECT_FALSE(NeedsRebuild(1600, 0, 100, 1600)) << "exactly 1/16 chained";
  EXPECT_TRUE(NeedsRebuild(1600, 0, 101, 1600));
  EXPECT_TRUE(NeedsRebuild(1600, 0, 101, 800));
  EXPECT_FALSE(NeedsRebuild(1600, 0, 101, 799)) << "the dynamic tree holds under half";
}

// Inputs inserted in sorted order keep splitting the newest leaf, so the dynamic tree deepens by
// a level every ten or so inserts and chains below depth 48: the chain rule rebuilds it (below
// 1024 samples at once), while the same inputs in random order never chain.
TEST(KdTreeTest, SortedInsertsChainAndRebuildRandomOrderDoesNot) {
  constexpr int kSamples = 800;
  std::vector<double> sorted(kSamples);
  for (int i = 0; i < kSamples; ++i) sorted[i] = i * 0.01;
  std::vector<double> shuffled = sorted;
  std::mt19937_64 rng(7);
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  for (const bool in_order : {true, false}) {
    SampleStore store(1, 1);
    const CompiledMetric metric(MetricOptions{}, 1);
    KdTree tree(&store, &metric);
    // The tree indexes each sample just after the store takes it, as Memory does.
    for (double x : in_order ? sorted : shuffled)
      tree.Insert(store.Insert(store.next_id(), &x, &x));
    const KdTreeStats stats = tree.stats();
    if (in_order) {
      EXPECT_GE(stats.rebuilds, 1u);
      EXPECT_GT(stats.main_size, 0u);
      EXPECT_EQ(stats.incremental_rebuilds, 0u);
    } else {
      EXPECT_EQ(stats.rebuilds, 0u);
      EXPECT_EQ(stats.dynamic_size, size_t{kSamples});
    }
    for (double q : {-1.0, 0.0, 0.005, 3.333, 7.99, 20.0}) {
      std::vector<Neighbor> got, want;
      tree.FindNearest(&q, 5, &got);
      BruteForceNearest(store, MetricOptions{}, &q, 5, &want);
      ASSERT_EQ(got.size(), want.size());
      for (size_t i = 0; i < got.size(); ++i) {
        EXPECT_EQ(got[i].id, want[i].id) << "query " << q << ", in order " << in_order;
        EXPECT_EQ(got[i].distance, want[i].distance);
      }
    }
  }
}

}  // namespace
}  // namespace dynamem
