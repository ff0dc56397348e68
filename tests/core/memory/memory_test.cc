// Memory and its kd-tree against the brute-force reference: every query of every memory (tree,
// scan, auto) must return exactly BruteForceNearest's ids and distances, over random
// interleavings of inserts, removals and FIFO evictions, all norms, scaled and periodic
// dimensions, exact ties, and across incremental rebuilds.
#include "core/memory/memory.h"

#include <cmath>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/memory/brute_force.h"
#include "core/memory/sample_store.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;

// Feeds the same samples to a kd-tree memory, a scan memory and an auto memory, mirrors them in
// a SampleStore for BruteForceNearest, and checks queries against it.
class Harness {
 public:
  explicit Harness(MemoryOptions options) : options_(options), mirror_(options.input_dim, 1) {
    for (SearchStrategy s : {SearchStrategy::kTree, SearchStrategy::kScan, SearchStrategy::kAuto}) {
      MemoryOptions o = options;
      o.search = s;
      auto m = Memory::Create(o);
      EXPECT_TRUE(m.ok()) << m.status();
      memories_.push_back(*std::move(m));
    }
  }

  void Add(const std::vector<double>& x) {
    const std::vector<double> y = {static_cast<double>(mirror_.next_id())};
    SampleId expected = kNoId;
    for (auto& m : memories_) {
      std::vector<SampleId> evicted;
      absl::StatusOr<SampleId> id = m->Add(x, y, &evicted);
      ASSERT_TRUE(id.ok()) << id.status();
      if (expected == kNoId) {
        expected = *id;
        for (SampleId e : evicted) mirror_.Release(mirror_.Erase(e));
        mirror_.Insert(*id, x.data(), y.data());
      }
      EXPECT_EQ(*id, expected);
    }
  }

  void Remove(SampleId id) {
    for (auto& m : memories_) ASSERT_TRUE(m->Remove(id).ok());
    mirror_.Release(mirror_.Erase(id));
  }

  // A random live id (precondition: not empty), found by probing the id range.
  SampleId RandomLiveId(std::mt19937_64& rng) {
    std::uniform_int_distribution<SampleId> pick(mirror_.OldestId(), mirror_.next_id() - 1);
    for (;;) {
      const SampleId id = pick(rng);
      if (mirror_.Find(id) != kNoSlot) return id;
    }
  }

  // Returns the number of queries whose answer differs from the reference in any memory.
  int Check(const std::vector<double>& q, int k) {
    std::vector<Neighbor> want;
    BruteForceNearest(mirror_, options_.metric, q.data(), k, &want);
    int mismatches = 0;
    for (size_t i = 0; i < memories_.size(); ++i) {
      std::vector<Neighbor> got;
      memories_[i]->FindNearest(q, k, &got);
      bool same = got.size() == want.size();
      for (size_t j = 0; same && j < got.size(); ++j) {
        same = got[j].id == want[j].id && got[j].distance == want[j].distance &&
               got[j].input == memories_[i]->input(got[j].id).data();
      }
      if (!same) {
        ++mismatches;
        ADD_FAILURE() << "memory " << i << " k=" << k << " size=" << mirror_.size()
                      << " first difference: " << Describe(got, want);
      }
    }
    return mismatches;
  }

  size_t size() const { return mirror_.size(); }
  Memory& tree() { return *memories_[0]; }
  void RebuildAll() {
    for (auto& m : memories_) m->RebuildIndex();
  }

 private:
  static std::string Describe(const std::vector<Neighbor>& got, const std::vector<Neighbor>& want) {
    for (size_t j = 0; j < std::max(got.size(), want.size()); ++j) {
      if (j >= got.size() || j >= want.size() || got[j].id != want[j].id ||
          got[j].distance != want[j].distance) {
        return absl::StrCat(
            "rank ", j, ": got ",
            j < got.size() ? absl::StrCat(got[j].id, "@", got[j].distance) : "-", " want ",
            j < want.size() ? absl::StrCat(want[j].id, "@", want[j].distance) : "-");
      }
    }
    return "input pointers";
  }

  MemoryOptions options_;
  SampleStore mirror_;
  std::vector<std::unique_ptr<Memory>> memories_;
};

struct Case {
  int dim;
  Norm norm;
  bool scaled;
  bool periodic;
};

std::string CaseName(const ::testing::TestParamInfo<Case>& info) {
  return absl::StrCat("d", info.param.dim, "_", NormName(info.param.norm),
                      info.param.scaled ? "_scaled" : "", info.param.periodic ? "_periodic" : "");
}

class RandomCase : public ::testing::TestWithParam<Case> {};

// Random-walk inputs (trajectory-like), with periodic dimensions wandering across many periods,
// random removals and a FIFO capacity; queries near stored points and near the seam.
TEST_P(RandomCase, MatchesBruteForce) {
  const Case c = GetParam();
  std::mt19937_64 rng(1000 + c.dim * 7 + static_cast<int>(c.norm) * 3 + c.scaled + 2 * c.periodic);
  std::normal_distribution<double> step(0.0, 0.3);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  MemoryOptions o;
  o.input_dim = c.dim;
  o.output_dim = 1;
  o.capacity = 1500;
  o.metric.norm = c.norm;
  if (c.scaled) {
    for (int i = 0; i < c.dim; ++i) o.metric.scales.push_back(0.25 + 2.0 * unit(rng));
  }
  if (c.periodic) {
    for (int i = 0; i < c.dim; ++i) o.metric.periods.push_back(i % 2 == 0 ? 2 * kPi : 0.0);
  }
  Harness h(o);
  std::vector<double> x(c.dim, 0.0);
  int queries = 0;
  for (int op = 0; op < 2500; ++op) {
    if (h.size() > 0 && unit(rng) < 0.15) {
      h.Remove(h.RandomLiveId(rng));
    } else {
      for (double& v : x) v += step(rng);
      h.Add(x);
    }
    if (op % 25 == 0) {
      std::vector<double> q = x;
      for (int i = 0; i < c.dim; ++i) {
        q[i] += 2.0 * step(rng);
        // Half the periodic queries sit just beside the seam at +-pi.
        if (c.periodic && i % 2 == 0 && unit(rng) < 0.5)
          q[i] = (unit(rng) < 0.5 ? -1 : 1) * (kPi - 0.01 * unit(rng));
      }
      const int k = std::vector<int>{1, 2, 5, 16, 40}[op / 25 % 5];
      EXPECT_EQ(h.Check(q, k), 0);
      ++queries;
    }
  }
  EXPECT_EQ(h.Check(x, 2000), 0);  // K > size: everything, in order
  EXPECT_GT(queries, 50);
}

std::vector<Case> AllCases() {
  std::vector<Case> cases;
  for (int dim : {1, 2, 3, 6, 11, 24}) {
    for (Norm norm : {Norm::kL1, Norm::kL2, Norm::kLinf}) {
      cases.push_back({dim, norm, false, false});
      cases.push_back({dim, norm, true, true});
    }
  }
  cases.push_back({3, Norm::kL1, true, false});
  cases.push_back({3, Norm::kL1, false, true});
  return cases;
}

INSTANTIATE_TEST_SUITE_P(Memory, RandomCase, ::testing::ValuesIn(AllCases()), CaseName);

// Integer grid points, each stored twice: distances tie everywhere, so the (distance, id) rule
// decides most ranks.
TEST(MemoryTest, ExactTiesOnIntegerGrid) {
  for (Norm norm : {Norm::kL1, Norm::kL2, Norm::kLinf}) {
    MemoryOptions o;
    o.input_dim = 3;
    o.output_dim = 1;
    o.metric.norm = norm;
    Harness h(o);
    std::mt19937_64 rng(7);
    std::uniform_int_distribution<int> coord(-4, 4);
    for (int i = 0; i < 3000; ++i) {
      std::vector<double> x = {double(coord(rng)), double(coord(rng)), double(coord(rng))};
      h.Add(x);
      if (i % 3 == 0) h.Add(x);
    }
    for (int i = 0; i < 200; ++i) {
      std::vector<double> q = {double(coord(rng)), double(coord(rng)), 0.5 * coord(rng)};
      EXPECT_EQ(h.Check(q, 1 + i % 30), 0);
    }
  }
}

// A rebuilt (static) tree over inputs whose values repeat: a median that repeats on both sides
// of the halving point moves to the end of its run, as long as no leaf is left empty. Discrete
// actions beside continuous states, an integer grid, one value in 90% of the samples, and all
// samples equal; queries exactly on the repeated values and between them.
TEST(MemoryTest, RebuiltTreesOverRepeatedValuesStayExact) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::uniform_int_distribution<int> small(-1, 1);
  using Draw = std::function<std::vector<double>()>;
  const std::vector<std::pair<std::string, Draw>> shapes = {
      {"discrete action",
       [&] {
         return std::vector<double>{unit(rng), unit(rng), 3.0 * small(rng)};
       }},
      {"integer grid",
       [&] {
         return std::vector<double>{double(small(rng)), double(small(rng)), double(small(rng))};
       }},
      {"mostly one value",
       [&] {
         return std::vector<double>{unit(rng) < 0.8 ? 0.5 : unit(rng), unit(rng), 0.0};
       }},
      {"all equal", [&] {
         return std::vector<double>{0.25, -0.5, 1.0};
       }}};
  for (const auto& [name, draw] : shapes) {
    for (Norm norm : {Norm::kL1, Norm::kL2}) {
      MemoryOptions o;
      o.input_dim = 3;
      o.output_dim = 1;
      o.metric.norm = norm;
      o.metric.periods =
          std::vector<double>{2.0, 0.0, 0.0};  // not = {...}: GCC 12 warns (-Wnonnull)
      Harness h(o);
      for (int i = 0; i < 3000; ++i) h.Add(draw());
      h.RebuildAll();
      EXPECT_EQ(h.tree().index_stats().main_size, 3000u) << name;
      for (int i = 0; i < 150; ++i) {
        std::vector<double> q = draw();
        if (i % 2 == 1) {  // between the repeated values
          q[0] = unit(rng);
          q[1] = unit(rng);
          q[2] = 1.5 * unit(rng);
        }
        EXPECT_EQ(h.Check(q, 1 + i % 12), 0) << name;
      }
      EXPECT_EQ(h.Check(draw(), 3000), 0) << name;
    }
  }
}

// The circular kd-tree: theta = 3.1 and theta = -3.1 are 2 pi - 6.2 apart, and points stored
// outside [-pi, pi) (theta + 2 pi n) are the same angle.
TEST(MemoryTest, PeriodicDimensionWrapsAtTheSeam) {
  MemoryOptions o;
  o.input_dim = 2;
  o.output_dim = 1;
  o.metric.periods = {2 * kPi, 0.0};
  o.search = SearchStrategy::kTree;
  auto m = *Memory::Create(o);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> theta(-2.5, 0.0);  // far from the seam
  for (int i = 0; i < 6000; ++i) ASSERT_TRUE(m->Add({theta(rng), 0.0}, {0.0}).ok());
  const SampleId far_side = *m->Add({-3.1, 0.0}, {1.0});
  const SampleId wrapped = *m->Add({3.11 + 4 * kPi, 0.0}, {2.0});  // the angle 3.11
  for (int i = 0; i < 6000; ++i) ASSERT_TRUE(m->Add({theta(rng) - 2 * kPi, 5.0}, {0.0}).ok());
  std::vector<Neighbor> got;
  m->FindNearest({3.1, 0.0}, 2, &got);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].id, wrapped);
  EXPECT_NEAR(got[0].distance, 0.01, 1e-9);
  EXPECT_EQ(got[1].id, far_side);
  EXPECT_NEAR(got[1].distance, 2 * kPi - 6.2, 1e-9);
}

// Periodic inputs so far apart that their difference overflows (1e308 - -1e308 = inf): the
// distance is still finite, the shorter way round, and the scan, the tree (dynamic and main)
// and the brute force all find both samples.
TEST(MemoryTest, PeriodicDistanceOfHugeValuesIsFinite) {
  const double p = 2 * kPi;
  const double d = AxisDistance(1e308, -1e308, p);
  EXPECT_TRUE(d >= 0.0 && d <= 0.5 * p) << d;
  const double a = std::fmod(1e308, p), b = std::fmod(-1e308, p);
  EXPECT_DOUBLE_EQ(d, AxisDistance(a, b, p));
  EXPECT_EQ(AxisDistance(0.5, 0.5 + 3 * p + 0.25, p), std::fmod(3 * p + 0.25, p));

  MemoryOptions o;
  o.input_dim = 1;
  o.output_dim = 1;
  o.metric.periods = {p};
  Harness h(o);
  h.Add({1e308});
  h.Add({0.0});
  for (bool rebuilt : {false, true}) {
    SCOPED_TRACE(rebuilt);
    if (rebuilt) h.RebuildAll();
    std::vector<Neighbor> got;
    h.tree().FindNearest({-1e308}, 2, &got);
    ASSERT_EQ(got.size(), 2u);
    for (const Neighbor& n : got) EXPECT_TRUE(std::isfinite(n.distance)) << n.distance;
    EXPECT_EQ(h.Check({-1e308}, 2), 0);
    EXPECT_EQ(h.Check({1e308}, 2), 0);
  }
}

// Past several rebuild cycles, with a capacity evicting the oldest samples and queries while
// an incremental build is in progress.
TEST(MemoryTest, IncrementalRebuildsStayExact) {
  MemoryOptions o;
  o.input_dim = 3;
  o.output_dim = 1;
  o.capacity = 12000;
  Harness h(o);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> step(0.0, 0.1);
  std::vector<double> x(3, 0.0);
  int queries_while_building = 0;
  for (int i = 0; i < 60000; ++i) {
    for (double& v : x) v += step(rng);
    h.Add(x);
    if (i % 997 == 0 && h.size() > 1) h.Remove(h.RandomLiveId(rng));
    if (i % 250 == 0) {
      if (h.tree().index_stats().building) ++queries_while_building;
      std::vector<double> q = x;
      for (double& v : q) v += 3 * step(rng);
      EXPECT_EQ(h.Check(q, 10), 0);
    }
  }
  const KdTreeStats stats = h.tree().index_stats();
  EXPECT_GE(stats.incremental_rebuilds, 4u);
  EXPECT_GT(queries_while_building, 5);
  EXPECT_LE(stats.dynamic_size + stats.tombstones, h.size());
  // A full rebuild leaves only the main tree, and answers stay the same.
  h.tree().RebuildIndex();
  EXPECT_EQ(h.tree().index_stats().dynamic_size, 0u);
  EXPECT_EQ(h.tree().index_stats().tombstones, 0u);
  EXPECT_EQ(h.tree().index_stats().main_size, h.size());
  EXPECT_EQ(h.Check(x, 25), 0);
}

// Bulk loading: with indexing deferred the memory stores, numbers and evicts as always (queries
// are exact by a scan meanwhile), reuses evicted slots at once, and RebuildIndex leaves one main
// tree over every live sample. Deferred from a memory that already has a main tree, dynamic
// samples and tombstones, with a periodic dimension and evictions at capacity.
TEST(MemoryTest, DeferredIndexingStaysExact) {
  MemoryOptions o;
  o.input_dim = 3;
  o.output_dim = 1;
  o.capacity = 3000;
  o.metric.periods = {2 * kPi, 0.0, 0.0};
  Harness h(o);
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> box(-kPi, kPi);
  auto random_point = [&] { return std::vector<double>{box(rng), box(rng), box(rng)}; };
  h.Add(random_point());
  // The store's first block (slots 0 to 4095) starts at the input of id 0, in slot 0.
  const double* block = h.tree().input(0).data();
  for (int i = 0; i < 800; ++i) h.Add(random_point());
  h.tree().RebuildIndex();
  for (int i = 0; i < 200; ++i) h.Add(random_point());
  for (int i = 0; i < 50; ++i) h.Remove(h.RandomLiveId(rng));
  ASSERT_GT(h.tree().index_stats().main_size, 0u);
  ASSERT_GT(h.tree().index_stats().dynamic_size + h.tree().index_stats().tombstones, 0u);
  h.tree().DeferIndexing();  // finishes a build in progress
  EXPECT_TRUE(h.tree().indexing_deferred());
  EXPECT_FALSE(h.tree().index_stats().building);
  const uint64_t rebuilds = h.tree().index_stats().rebuilds;
  for (int i = 0; i < 20000; ++i) {
    h.Add(random_point());
    if (i % 331 == 0) h.Remove(h.RandomLiveId(rng));
    if (i % 1000 == 0) {
      EXPECT_EQ(h.Check(random_point(), 7), 0);
    }
  }
  EXPECT_EQ(h.tree().index_stats().rebuilds, rebuilds);  // no build ran meanwhile
  // Evicted slots were reused: every live sample is still in the first block (which holds
  // capacity plus the samples of before the deferral, tombstoned until the rebuild).
  h.tree().ForEach([&](SampleId id, absl::Span<const double> x, absl::Span<const double>) {
    EXPECT_TRUE(x.data() >= block && x.data() < block + 4096 * 3) << "id " << id;
  });
  h.tree().RebuildIndex();
  EXPECT_FALSE(h.tree().indexing_deferred());
  const KdTreeStats stats = h.tree().index_stats();
  EXPECT_EQ(stats.rebuilds, rebuilds + 1);
  EXPECT_EQ(stats.main_size, h.size());
  EXPECT_EQ(stats.dynamic_size, 0u);
  EXPECT_EQ(stats.tombstones, 0u);
  for (int i = 0; i < 300; ++i) EXPECT_EQ(h.Check(random_point(), 1 + i % 12), 0);
  // Online again afterwards.
  for (int i = 0; i < 3000; ++i) {
    h.Add(random_point());
    if (i % 100 == 0) {
      EXPECT_EQ(h.Check(random_point(), 5), 0);
    }
  }
}

// IndexDeferred ends a deferral as suits the memory: one main tree without a capacity; at
// capacity the deferred samples go into the dynamic tree as Add would put them, and the
// evictions that follow leave it in place (no tombstone, no build). Exact all along.
TEST(MemoryTest, IndexDeferredSuitsTheMemory) {
  for (size_t capacity : {size_t{0}, size_t{4000}}) {
    SCOPED_TRACE(capacity);
    MemoryOptions o;
    o.input_dim = 3;
    o.output_dim = 1;
    o.capacity = capacity;
    o.metric.periods = {2 * kPi, 0.0, 0.0};
    Harness h(o);
    std::mt19937_64 rng(47);
    std::uniform_real_distribution<double> box(-kPi, kPi);
    auto random_point = [&] { return std::vector<double>{box(rng), box(rng), box(rng)}; };
    h.tree().DeferIndexing();
    for (int i = 0; i < 9000; ++i) {
      h.Add(random_point());
      if (i % 101 == 0) h.Remove(h.RandomLiveId(rng));
    }
    h.tree().IndexDeferred();
    EXPECT_FALSE(h.tree().indexing_deferred());
    KdTreeStats s = h.tree().index_stats();
    EXPECT_EQ(s.main_size, capacity > 0 ? 0u : h.size());
    EXPECT_EQ(s.dynamic_size, capacity > 0 ? h.size() : 0u);
    EXPECT_EQ(s.tombstones, 0u);
    for (int i = 0; i < 100; ++i) EXPECT_EQ(h.Check(random_point(), 1 + i % 9), 0);
    for (int i = 0; i < 6000; ++i) {
      h.Add(random_point());
      if (i % 500 == 0) {
        EXPECT_EQ(h.Check(random_point(), 5), 0);
      }
    }
    if (capacity > 0) {
      s = h.tree().index_stats();
      EXPECT_EQ(s.rebuilds, 0u);
      EXPECT_EQ(s.tombstones, 0u);
      EXPECT_EQ(s.dynamic_size, capacity);
    }
  }
}

// A daemon's session memory before and after a restart: a snapshot's samples bulk loaded and a
// few added online, then the same samples bulk loaded in one go. On pendulum-like inputs (the
// session's metric: L1, theta periodic) full of exact repeats, theta at +pi and -pi (one angle
// whose distances differ in the last bit), -0.0 and denormals, both answer the brute force's
// neighbours, ties included, for the service tests' query grid and for stored points.
TEST(MemoryTest, BulkLoadPlusOnlineAddsAnswersAsOneBulkLoad) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double special[] = {kPi, -kPi, -0.0, 0.0, 4.9e-324, 3.1, -3.1};
  std::vector<std::vector<double>> inputs;
  while (inputs.size() < 355) {
    const double u = -3.0 + 3.0 * static_cast<int>(rng() % 3);
    const double r = unit(rng);
    if (r < 0.25 && !inputs.empty()) {
      inputs.push_back(inputs[rng() % inputs.size()]);
    } else if (r < 0.5) {
      inputs.push_back({special[rng() % 7], r < 0.4 ? special[rng() % 7] : 16 * unit(rng) - 8, u});
    } else {
      inputs.push_back({(2 * unit(rng) - 1) * kPi, 16 * unit(rng) - 8, u});
    }
  }
  for (size_t capacity : {size_t{0}, size_t{300}}) {
    SCOPED_TRACE(capacity);
    MemoryOptions o;
    o.input_dim = 3;
    o.output_dim = 1;
    o.capacity = capacity;
    o.metric.periods = {kPi - -kPi, 0.0, 0.0};
    // The session's memory with its last `online` samples added after the bulk load.
    const auto fill = [&](Harness& h, size_t online) {
      h.tree().DeferIndexing();
      for (size_t i = 0; i < inputs.size(); ++i) {
        if (i == inputs.size() - online) h.tree().IndexDeferred();
        h.Add(inputs[i]);
      }
      if (online == 0) h.tree().IndexDeferred();
    };
    Harness live(o), restarted(o);
    fill(live, 5);
    fill(restarted, 0);
    std::vector<std::vector<double>> queries;
    for (int i = 0; i < 40; ++i) {
      queries.push_back({-3.1 + 0.155 * i, -8 + 0.4 * i, -3.0 + 3.0 * (i % 3)});
    }
    for (int i = 0; i < 60; ++i) queries.push_back(inputs[rng() % inputs.size()]);
    for (const std::vector<double>& q : queries) {
      for (int k : {1, 5, 12}) {
        EXPECT_EQ(live.Check(q, k), 0) << "live";
        EXPECT_EQ(restarted.Check(q, k), 0) << "restarted";
      }
    }
  }
}

// Every live slot sits in exactly one tree (or is a tombstone of one): the index's own count.
void ExpectEachSlotIndexedOnce(Harness& h) {
  const KdTreeStats s = h.tree().index_stats();
  EXPECT_EQ(s.main_size + s.dynamic_size, h.size() + s.tombstones)
      << "main " << s.main_size << " dynamic " << s.dynamic_size << " tombstones " << s.tombstones;
}

// IndexDeferred inserts the deferred samples one by one; a build that the rebuild rule starts
// part way through (here: the tombstones that the deferral's evictions left) must not take
// into its snapshot the deferred samples not inserted yet, which would then sit in two trees
// (duplicate answers, a missed neighbour, and a removal releasing a slot still referenced).
TEST(MemoryTest, IndexDeferredAfterTombstoningEvictionsIndexesEachSampleOnce) {
  MemoryOptions o;
  o.input_dim = 2;
  o.output_dim = 1;
  o.capacity = 600;
  Harness h(o);
  std::mt19937_64 rng(53);
  std::uniform_real_distribution<double> box(-1.0, 1.0);
  auto random_point = [&] { return std::vector<double>{box(rng), box(rng)}; };
  for (int i = 0; i < 600; ++i) h.Add(random_point());
  h.tree().DeferIndexing();
  for (int i = 0; i < 300; ++i) h.Add(random_point());  // evicts (tombstones) 300 tree slots
  ASSERT_EQ(h.tree().index_stats().tombstones, 300u);
  h.tree().IndexDeferred();
  ExpectEachSlotIndexedOnce(h);
  for (int i = 0; i < 200; ++i) {
    const int k = i < 190 ? 1 + i % 40 : static_cast<int>(h.size());
    EXPECT_EQ(h.Check(random_point(), k), 0);
  }
  for (int i = 0; i < 2000; ++i) {
    h.Add(random_point());
    if (i % 7 == 0) h.Remove(h.RandomLiveId(rng));
    if (i % 100 == 0) {
      ExpectEachSlotIndexedOnce(h);
      EXPECT_EQ(h.Check(random_point(), 1 + i % 30), 0);
    }
  }
  ExpectEachSlotIndexedOnce(h);
  EXPECT_EQ(h.Check(random_point(), static_cast<int>(h.size())), 0);
}

// The same through the chained-samples rule: inserts sorted along one input chain past depth
// 48, and the rule starts an (incremental) build while IndexDeferred is still inserting.
TEST(MemoryTest, IndexDeferredOfSortedInsertsIndexesEachSampleOnce) {
  MemoryOptions o;
  o.input_dim = 2;
  o.output_dim = 1;
  o.capacity = 6000;
  Harness h(o);
  std::mt19937_64 rng(59);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  h.tree().DeferIndexing();
  for (int i = 0; i < 5000; ++i) h.Add({1e-3 * i, 1e-3 * unit(rng)});
  h.tree().IndexDeferred();
  EXPECT_GE(h.tree().index_stats().rebuilds + h.tree().index_stats().building, 1u)
      << "the chained-samples rule did not start a build";
  ExpectEachSlotIndexedOnce(h);
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(h.Check({5.0 * unit(rng), 1e-3 * unit(rng)}, 1 + i % 40), 0);
  }
  for (int i = 0; i < 3000; ++i) {
    h.Add({5.0 + 1e-3 * i, 1e-3 * unit(rng)});
    if (i % 11 == 0) h.Remove(h.RandomLiveId(rng));
    if (i % 100 == 0) {
      ExpectEachSlotIndexedOnce(h);
      EXPECT_EQ(h.Check({8.0 * unit(rng), 1e-3 * unit(rng)}, 1 + i % 30), 0);
    }
  }
  ExpectEachSlotIndexedOnce(h);
}

// The search order follows the queries: spread-out queries find their nearest neighbours in the
// main tree, which holds most samples, and make it go first; queries next to the newest
// samples make the dynamic trees go first again. Answers are exact in either order.
TEST(MemoryTest, SearchOrderFollowsTheQueries) {
  MemoryOptions o;
  o.input_dim = 3;
  o.output_dim = 1;
  Harness h(o);
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> box(-1.0, 1.0);
  for (int i = 0; i < 5000; ++i) h.Add({box(rng), box(rng), box(rng)});
  h.tree().RebuildIndex();
  std::normal_distribution<double> step(0.0, 0.002);
  std::vector<double> x = {0.5, 0.5, 0.5};
  auto walk = [&] {
    for (double& v : x) v += step(rng);
    h.Add(x);
  };
  for (int i = 0; i < 200; ++i) walk();
  EXPECT_FALSE(h.tree().index_stats().main_first);
  for (int i = 0; i < 300; ++i) EXPECT_EQ(h.Check({box(rng), box(rng), box(rng)}, 5), 0);
  EXPECT_TRUE(h.tree().index_stats().main_first);
  for (int i = 0; i < 300; ++i) {
    walk();
    std::vector<double> q = x;
    for (double& v : q) v += step(rng);
    EXPECT_EQ(h.Check(q, 5), 0);
  }
  EXPECT_FALSE(h.tree().index_stats().main_first);
  EXPECT_GT(h.tree().index_stats().dynamic_size, 0u);
}

// Dynamic-tree splits keep an empty gap between their sides; later inserts that land in a gap
// move the nearer side's bound. Coarse points first, then ever finer ones in between (and in a
// periodic dimension, the same angles shifted by whole periods), with queries in the gaps.
TEST(MemoryTest, InsertsIntoSplitGapsStayExact) {
  for (bool periodic : {false, true}) {
    MemoryOptions o;
    o.input_dim = 2;
    o.output_dim = 1;
    if (periodic) o.metric.periods = {8.0, 0.0};
    Harness h(o);
    std::mt19937_64 rng(17);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    for (double spacing = 1.0; spacing > 1.0 / 64; spacing /= 2) {
      for (double x = 0.0; x < 8.0; x += spacing) {
        const double shift = periodic ? 8.0 * std::floor(3 * unit(rng) - 1) : 0.0;
        h.Add({x + shift + 0.01 * unit(rng), unit(rng)});
      }
      for (int i = 0; i < 20; ++i) {
        std::vector<double> q = {8.0 * unit(rng), unit(rng)};
        EXPECT_EQ(h.Check(q, 1 + i % 7), 0);
      }
    }
    EXPECT_GT(h.tree().index_stats().dynamic_size, 0u);
  }
}

// Split bounds and leaf boxes are stored as floats rounded outward: values beyond the float
// range, and distinct doubles that round to the same float, must not lose a neighbour.
TEST(MemoryTest, FloatRoundedBoundsStayExact) {
  for (Norm norm : {Norm::kL1, Norm::kL2, Norm::kLinf}) {
    MemoryOptions o;
    o.input_dim = 2;
    o.output_dim = 1;
    o.metric.norm = norm;
    Harness h(o);
    std::mt19937_64 rng(23);
    std::uniform_int_distribution<int> pick(0, 3);
    std::uniform_int_distribution<int> step(-50, 50);
    auto value = [&](int kind) {
      switch (kind) {
        case 0:
          return 1.0 + step(rng) * 0x1p-40;  // 101 doubles, a handful of floats
        case 1:
          return step(rng) * 1e37;  // beyond the float range for |step| >= 35
        case 2:
          return -1.0 - step(rng) * 0x1p-45;
        default:
          return step(rng) * 0.01;
      }
    };
    for (int i = 0; i < 3000; ++i) {
      h.Add({value(pick(rng)), value(pick(rng))});
      if (i % 50 == 0) {
        std::vector<double> q = {value(pick(rng)), value(pick(rng))};
        EXPECT_EQ(h.Check(q, 1 + i % 9), 0);
      }
    }
  }
}

// Checks the per-insert bound behind the 1 ms target on one insert order: above the
// synchronous-build size, no mutation does more build work than the step budget plus one node's
// choice of dimension (32 sampled points times dim). Returns the incremental rebuilds. With
// `rebuild_at` >= 0, RebuildIndex puts every sample in a main tree after that insert.
uint64_t CheckBoundedBuildWork(size_t capacity, int n, int rebuild_at,
                               const std::function<void(int, std::vector<double>*)>& next) {
  MemoryOptions o;
  o.input_dim = 3;
  o.output_dim = 1;
  o.capacity = capacity;
  auto m = *Memory::Create(o);
  std::vector<double> x(3, 0.0);
  int64_t total_work = 0;
  for (int i = 0; i < n; ++i) {
    next(i, &x);
    EXPECT_TRUE(m->Add(x, {0.0}).ok());
    if (i == rebuild_at) m->RebuildIndex();
    const KdTreeStats s = m->index_stats();
    total_work += s.last_mutation_work;
    if (m->size() >= 1024) {
      EXPECT_LE(s.last_mutation_work, s.step_budget + 32 * 3) << i;
      if (s.last_mutation_work > s.step_budget + 32 * 3) break;
    }
    // The tombstone rule's bound (kd_tree.h), with the removals while a build runs.
    EXPECT_LE(s.tombstones, 3 * m->size() / 8 + 64) << i;
  }
  EXPECT_GT(total_work, 0);
  return m->index_stats().incremental_rebuilds;
}

// Both rebuild triggers: FIFO eviction at capacity (tombstones, once the samples sit in a main
// tree, as after a bulk load) and an insert order sorted along one dimension (depth), each
// rebuilding incrementally within the per-insert bound.
TEST(MemoryTest, EveryInsertDoesBoundedBuildWork) {
  std::mt19937_64 rng(29);
  std::normal_distribution<double> step(0.0, 0.1);
  const uint64_t fifo =
      CheckBoundedBuildWork(30000, 60000, 29999, [&](int, std::vector<double>* x) {
        for (double& v : *x) v += step(rng);
      });
  EXPECT_GE(fifo, 3u);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const uint64_t sorted = CheckBoundedBuildWork(0, 60000, -1, [&](int i, std::vector<double>* x) {
    *x = {1e-3 * i, 1e-3 * unit(rng), 1e-3 * unit(rng)};
  });
  EXPECT_GE(sorted, 3u);
}

// A memory that only grows along trajectories in a bounded state space (episodes of 200 steps
// of a damped random walk from random starts, as a robot's) keeps one dynamic tree: no rebuild,
// no main tree.
TEST(MemoryTest, GrowingMemoryKeepsOneTree) {
  MemoryOptions o;
  o.input_dim = 3;
  o.output_dim = 1;
  Harness h(o);
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> start(-1.0, 1.0);
  std::normal_distribution<double> kick(0.0, 0.02);
  std::vector<double> x(3), v(3);
  for (int i = 0; i < 60000; ++i) {
    for (int d = 0; d < 3; ++d) {
      if (i % 200 == 0) x[d] = start(rng), v[d] = 0.0;
      v[d] = 0.97 * v[d] + kick(rng);
      x[d] += v[d];
    }
    h.Add(x);
    if (i % 500 == 0) {
      std::vector<double> q = x;
      for (double& c : q) c += kick(rng);
      EXPECT_EQ(h.Check(q, 5), 0);
    }
  }
  const KdTreeStats s = h.tree().index_stats();
  EXPECT_EQ(s.rebuilds, 0u);
  EXPECT_EQ(s.main_size, 0u);
  EXPECT_EQ(s.dynamic_size, h.size());
}

// A FIFO memory along bounded trajectories, with removals by id besides the evictions: the
// dynamic tree removes in place (its leaves found by descending, emptied leaves collapsed,
// thin siblings merged), so nothing is ever tombstoned, no main tree is ever built, and the
// index's bytes per sample stay bounded; every answer stays exact, at the seam of a periodic
// dimension too.
TEST(MemoryTest, FifoMemoryRemovesInPlaceAndKeepsOneTree) {
  MemoryOptions o;
  o.input_dim = 3;
  o.output_dim = 1;
  o.capacity = 30000;
  o.metric.periods = {2 * kPi, 0.0, 0.0};
  Harness h(o);
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<double> start(-1.0, 1.0);
  std::normal_distribution<double> kick(0.0, 0.02);
  std::vector<double> x(3), v(3);
  double max_bytes = 0;
  for (int i = 0; i < 90000; ++i) {
    for (int d = 0; d < 3; ++d) {
      if (i % 200 == 0) x[d] = (d == 0 ? kPi : 1.0) * start(rng), v[d] = 0.0;
      v[d] = 0.97 * v[d] + (d == 0 ? 5 : 1) * kick(rng);
      x[d] += v[d];
    }
    x[0] = std::remainder(x[0], 2 * kPi);
    h.Add(x);
    if (i % 7 == 0 && h.size() > 1) h.Remove(h.RandomLiveId(rng));
    if (i % 1000 == 0) {
      std::vector<double> q = x;
      for (double& c : q) c += kick(rng);
      EXPECT_EQ(h.Check(q, 5), 0);
      EXPECT_EQ(h.Check({kPi * start(rng), start(rng), start(rng)}, 9), 0);
      EXPECT_EQ(h.Check({3.14, start(rng), start(rng)}, 5), 0);
    }
    if (i >= 40000 && i % 256 == 0) {
      max_bytes = std::max(max_bytes, double(h.tree().IndexBytes()) / h.tree().size());
    }
  }
  const KdTreeStats s = h.tree().index_stats();
  EXPECT_EQ(s.rebuilds, 0u);
  EXPECT_EQ(s.main_size, 0u);
  EXPECT_EQ(s.tombstones, 0u);
  EXPECT_EQ(s.dynamic_size, h.size());
  // A growing memory's index holds about 15 bytes per sample (IndexOverheadIsSmall); a FIFO
  // one whose leaves thinned out without merging held 19 (docs/benchmarks.md).
  EXPECT_LT(max_bytes, 18.5);
}

// Removing every sample, in random order, empties the dynamic tree leaf by leaf (collapsing
// and merging down to the root) with exact answers all the way, and it grows again after.
// The second round puts the points on a coarse grid: many coincide (chained leaves, a main
// tree built by the chain rule) and share split values (either side of a split may hold them).
TEST(MemoryTest, RemovingEverySampleStaysExact) {
  MemoryOptions o;
  o.input_dim = 2;
  o.output_dim = 1;
  Harness h(o);
  std::mt19937_64 rng(43);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::uniform_int_distribution<int> grid(0, 9);
  for (int round = 0; round < 2; ++round) {
    for (int i = 0; i < 3000; ++i) {
      if (round == 0) {
        h.Add({unit(rng), unit(rng)});
      } else {
        h.Add({0.1 * grid(rng), i % 3 == 0 ? unit(rng) : 0.5});
      }
    }
    if (round == 0) {
      EXPECT_EQ(h.tree().index_stats().rebuilds, 0u);
    } else {
      EXPECT_GT(h.tree().index_stats().rebuilds, 0u);
    }
    while (h.size() > 0) {
      h.Remove(h.RandomLiveId(rng));
      if (h.size() % 97 == 0 && h.size() > 0) {
        EXPECT_EQ(h.Check({unit(rng), unit(rng)}, 1 + h.size() % 11), 0);
      }
    }
    EXPECT_EQ(h.tree().index_stats().dynamic_size, 0u);
    if (round == 0) {
      EXPECT_EQ(h.tree().index_stats().tombstones, 0u);
    }
  }
  h.Add({0.25, 0.75});
  EXPECT_EQ(h.Check({0.0, 0.0}, 3), 0);
}

// Adversarial insert orders for the depth rule: sorted along one dimension (ascending,
// descending, and in a periodic dimension wrapping round many periods), with exact queries next
// to the newest points and anywhere, random removals, and a FIFO capacity in one of them.
TEST(MemoryTest, SortedInsertOrdersStayExactAndGetFlattened) {
  struct Order {
    double slope;
    size_t capacity;
    bool periodic;
  };
  for (const Order& order : {Order{1e-3, 0, false}, Order{-1e-3, 0, false},
                             Order{1e-3, 5000, false}, Order{1e-2, 0, true}}) {
    MemoryOptions o;
    o.input_dim = 3;
    o.output_dim = 1;
    o.capacity = order.capacity;
    if (order.periodic) o.metric.periods = {2 * kPi, 0.0, 0.0};
    Harness h(o);
    std::mt19937_64 rng(37);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::vector<double> x;
    for (int i = 0; i < 20000; ++i) {
      x = {order.slope * i, 1e-3 * unit(rng), 1e-3 * unit(rng)};
      h.Add(x);
      if (i % 613 == 0 && h.size() > 1) h.Remove(h.RandomLiveId(rng));
      if (i % 400 == 0) {
        std::vector<double> near = x;
        near[1] += 1e-3;
        EXPECT_EQ(h.Check(near, 5), 0);
        EXPECT_EQ(h.Check({order.slope * i * unit(rng), 1e-3 * unit(rng), 1e-3 * unit(rng)}, 9), 0);
      }
    }
    // Chains past depth 48 were flattened: the dynamic tree is at most half of the memory,
    // apart from what a build in progress (finishing within live / 8 inserts) let in.
    const KdTreeStats s = h.tree().index_stats();
    EXPECT_GE(s.rebuilds, 2u);
    EXPECT_LE(s.dynamic_size, h.size() * 2 / 3 + 32);
  }
}

TEST(MemoryTest, EmptyMemoryAndZeroK) {
  MemoryOptions o;
  o.input_dim = 2;
  o.output_dim = 1;
  for (SearchStrategy s : {SearchStrategy::kTree, SearchStrategy::kScan, SearchStrategy::kAuto}) {
    o.search = s;
    auto m = *Memory::Create(o);
    std::vector<Neighbor> out = {Neighbor{}};
    m->FindNearest({0.0, 0.0}, 3, &out);
    EXPECT_TRUE(out.empty());
    ASSERT_TRUE(m->Add({1.0, 1.0}, {2.0}).ok());
    m->FindNearest({0.0, 0.0}, 0, &out);
    EXPECT_TRUE(out.empty());
    m->FindNearest({0.0, 0.0}, 5, &out);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_EQ(out[0].distance, 2.0);
    EXPECT_EQ(out[0].output[0], 2.0);
    ASSERT_TRUE(m->Remove(0).ok());
    m->FindNearest({0.0, 0.0}, 5, &out);
    EXPECT_TRUE(out.empty());
  }
}

TEST(MemoryTest, CapacityEvictsOldestFirst) {
  MemoryOptions o;
  o.input_dim = 1;
  o.output_dim = 1;
  o.capacity = 3;
  auto m = *Memory::Create(o);
  std::vector<SampleId> evicted;
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(m->Add({double(i)}, {0.0}, &evicted).ok());
  EXPECT_EQ(evicted, (std::vector<SampleId>{0, 1}));
  EXPECT_EQ(m->size(), 3u);
  ASSERT_TRUE(m->Remove(3).ok());
  evicted.clear();
  ASSERT_TRUE(m->Add({9.0}, {0.0}, &evicted).ok());  // below capacity again: nothing evicted
  EXPECT_TRUE(evicted.empty());
  ASSERT_TRUE(m->Add({10.0}, {0.0}, &evicted).ok());
  EXPECT_EQ(evicted, (std::vector<SampleId>{2}));
  std::vector<SampleId> ids;
  m->ForEach(
      [&](SampleId id, absl::Span<const double>, absl::Span<const double>) { ids.push_back(id); });
  EXPECT_EQ(ids, (std::vector<SampleId>{4, 5, 6}));
}

TEST(MemoryTest, RemoveUnknownIdIsNotFound) {
  MemoryOptions o;
  o.input_dim = 1;
  o.output_dim = 1;
  auto m = *Memory::Create(o);
  ASSERT_TRUE(m->Add({1.0}, {1.0}).ok());
  EXPECT_EQ(m->Remove(7).code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(m->Remove(0).ok());
  absl::Status again = m->Remove(0);
  EXPECT_EQ(again.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(again.message(), HasSubstr("id"));
}

TEST(MemoryTest, AddWithIdRequiresGrowingIds) {
  MemoryOptions o;
  o.input_dim = 1;
  o.output_dim = 1;
  auto m = *Memory::Create(o);
  ASSERT_TRUE(m->AddWithId(10, {1.0}, {1.0}).ok());
  EXPECT_EQ(m->next_id(), 11u);
  absl::Status s = m->AddWithId(10, {1.0}, {1.0});
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("id: must be >= 11"));
  EXPECT_FALSE(m->AddWithId(3, {1.0}, {1.0}).ok());
  EXPECT_FALSE(m->AddWithId(kNoId, {1.0}, {1.0}).ok());
  ASSERT_TRUE(m->AddWithId(20, {2.0}, {2.0}).ok());
  EXPECT_FALSE(m->Contains(15));
  EXPECT_EQ(*m->Add({3.0}, {3.0}), 21u);
}

TEST(MemoryTest, RejectsBadValuesNamingTheField) {
  MemoryOptions o;
  o.input_dim = 2;
  o.output_dim = 1;
  auto m = *Memory::Create(o);
  absl::StatusOr<SampleId> r = m->Add({1.0, NAN}, {1.0});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("input[1]"));
  r = m->Add({1.0, 2.0}, {INFINITY});
  EXPECT_THAT(r.status().message(), HasSubstr("output[0]"));
  r = m->Add({1.0}, {1.0});
  EXPECT_THAT(r.status().message(), HasSubstr("input: has 1 values, expected 2"));
  EXPECT_EQ(m->size(), 0u);
}

TEST(MemoryTest, OptionValidationNamesTheField) {
  auto message = [](MemoryOptions o) { return std::string(o.Validate().message()); };
  MemoryOptions o;
  o.input_dim = 2;
  o.output_dim = 1;
  EXPECT_TRUE(o.Validate().ok());
  MemoryOptions bad = o;
  bad.input_dim = 0;
  EXPECT_THAT(message(bad), HasSubstr("input_dim: must be in [1, 4096]"));
  bad = o;
  bad.output_dim = -1;
  EXPECT_THAT(message(bad), HasSubstr("output_dim"));
  bad = o;
  bad.capacity = (size_t{1} << 31) + 1;
  EXPECT_THAT(message(bad), HasSubstr("capacity"));
  bad = o;
  bad.metric.scales = {1.0, 0.0};
  EXPECT_THAT(message(bad), HasSubstr("metric.scales[1]: must be finite and > 0"));
  bad = o;
  bad.metric.scales = {1.0};
  EXPECT_THAT(message(bad), HasSubstr("metric.scales: has 1 entries, expected 0 or 2"));
  bad = o;
  bad.metric.periods = {-1.0, 0.0};
  EXPECT_THAT(message(bad), HasSubstr("metric.periods[0]"));
  EXPECT_FALSE(Memory::Create(bad).ok());
}

TEST(MemoryTest, IndexOverheadIsSmall) {
  MemoryOptions o;
  o.input_dim = 3;
  o.output_dim = 1;
  auto m = *Memory::Create(o);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> step(0.0, 0.1);
  std::vector<double> x(3, 0.0);
  for (int i = 0; i < 50000; ++i) {
    for (double& v : x) v += step(rng);
    ASSERT_TRUE(m->Add(x, {0.0}).ok());
  }
  m->RebuildIndex();
  EXPECT_LT(double(m->IndexBytes()) / m->size(), 16.0);
}

}  // namespace
}  // namespace dynamem
