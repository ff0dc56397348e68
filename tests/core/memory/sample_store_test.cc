// SampleStore's bookkeeping against a plain map of what was inserted and erased: ids to slots,
// slots that never move, erased slots reused only after Release, the oldest live id, and blocks
// past the first.
#include "core/memory/sample_store.h"

#include <cstdint>
#include <map>
#include <random>
#include <vector>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(SampleStoreTest, KeepsValuesUnderTheirIdsAndSlots) {
  SampleStore store(2, 1);
  const double in0[2] = {1.0, 2.0};
  const double out0[1] = {3.0};
  const double in1[2] = {4.0, 5.0};
  const double out1[1] = {6.0};
  const Slot s0 = store.Insert(store.next_id(), in0, out0);
  const Slot s1 = store.Insert(7, in1, out1);  // ids may skip
  EXPECT_EQ(store.size(), 2u);
  EXPECT_EQ(store.next_id(), 8u);
  EXPECT_EQ(store.Find(0), s0);
  EXPECT_EQ(store.Find(7), s1);
  EXPECT_EQ(store.Find(3), kNoSlot);
  EXPECT_EQ(store.Find(8), kNoSlot);
  EXPECT_EQ(store.id(s1), 7u);
  EXPECT_EQ(store.input(s1)[1], 5.0);
  EXPECT_EQ(store.output(s0)[0], 3.0);
  EXPECT_EQ(store.OldestId(), 0u);
}

TEST(SampleStoreTest, AnErasedSlotIsReusedOnlyAfterItIsReleased) {
  SampleStore store(1, 1);
  const double x = 1.0;
  const Slot a = store.Insert(store.next_id(), &x, &x);
  store.Insert(store.next_id(), &x, &x);
  EXPECT_EQ(store.Erase(0), a);
  EXPECT_EQ(store.id(a), kNoId);
  EXPECT_EQ(store.input(a)[0], 1.0);  // the values stay until the slot is released
  EXPECT_EQ(store.OldestId(), 1u);
  const Slot c = store.Insert(store.next_id(), &x, &x);
  EXPECT_NE(c, a);
  store.Release(a);
  const double y = 9.0;
  EXPECT_EQ(store.Insert(store.next_id(), &y, &y), a);
  EXPECT_EQ(store.id(a), 3u);
  EXPECT_EQ(store.input(a)[0], 9.0);
}

TEST(SampleStoreTest, EmptiedStoreRestartsItsIdMapAtTheNextId) {
  SampleStore store(1, 1);
  const double x = 0.0;
  for (int i = 0; i < 5; ++i) store.Insert(store.next_id(), &x, &x);
  for (SampleId id = 0; id < 5; ++id) store.Erase(id);
  EXPECT_EQ(store.size(), 0u);
  EXPECT_EQ(store.OldestId(), kNoId);
  store.Insert(1000, &x, &x);
  EXPECT_EQ(store.OldestId(), 1000u);
  EXPECT_LE(store.OverheadBytes(), 1024u);  // no map entries for the 995 ids never stored
}

TEST(SampleStoreTest, RandomInsertsAndErasesMatchAMap) {
  std::mt19937_64 rng(17);
  SampleStore store(3, 2);
  std::map<SampleId, std::pair<Slot, double>> live;  // id -> slot, the value stored
  std::vector<Slot> erased;
  std::map<Slot, SampleId> slot_owner;
  for (int step = 0; step < 3 * static_cast<int>(SampleStore::kBlockSize); ++step) {
    const uint64_t r = rng() % 10;
    if (r < 6 || live.empty()) {
      const SampleId id = store.next_id() + rng() % 3;
      const double v = static_cast<double>(id) * 0.5;
      const double in[3] = {v, -v, 1.0};
      const double out[2] = {v + 1.0, v + 2.0};
      const Slot s = store.Insert(id, in, out);
      ASSERT_FALSE(slot_owner.count(s)) << "slot " << s << " handed out twice";
      slot_owner[s] = id;
      live[id] = {s, v};
    } else if (r < 9) {
      // Erase the oldest or a random live id.
      auto it = live.begin();
      if (r == 8) std::advance(it, static_cast<long>(rng() % live.size()));
      EXPECT_EQ(store.Erase(it->first), it->second.first);
      erased.push_back(it->second.first);
      live.erase(it);
    } else if (!erased.empty()) {
      store.Release(erased.back());
      slot_owner.erase(erased.back());
      erased.pop_back();
    }
  }
  ASSERT_GT(store.num_blocks(), 1u);
  ASSERT_EQ(store.size(), live.size());
  EXPECT_EQ(store.OldestId(), live.begin()->first);
  for (const auto& [id, slot_value] : live) {
    const auto [slot, v] = slot_value;
    ASSERT_EQ(store.Find(id), slot);
    EXPECT_EQ(store.id(slot), id);
    EXPECT_EQ(store.input(slot)[1], -v);  // a stored sample never moved
    EXPECT_EQ(store.output(slot)[1], v + 2.0);
  }
  std::vector<SampleId> visited;
  store.ForEachById([&](Slot s) { visited.push_back(store.id(s)); });
  std::vector<SampleId> expected;
  for (const auto& entry : live) expected.push_back(entry.first);
  EXPECT_EQ(visited, expected);
  // The block view agrees with the slot accessors.
  size_t live_in_blocks = 0;
  for (size_t b = 0; b < store.num_blocks(); ++b) {
    for (Slot i = 0; i < SampleStore::kBlockSize; ++i) {
      const Slot s = static_cast<Slot>(b << SampleStore::kBlockBits) + i;
      if (s >= store.slot_end()) break;
      EXPECT_EQ(store.block_ids(b)[i], store.id(s));
      EXPECT_EQ(store.block_inputs(b) + size_t{i} * 3, store.input(s));
      if (store.block_ids(b)[i] != kNoId) ++live_in_blocks;
    }
  }
  EXPECT_EQ(live_in_blocks, live.size());
}

}  // namespace
}  // namespace dynamem
