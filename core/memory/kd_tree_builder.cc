#include <algorithm>
#include <cassert>
#include <utility>

#include "core/memory/kd_tree_internal.h"

namespace dynamem {
namespace kd_tree_internal {

Builder::Builder(const SampleStore& store, const CompiledMetric& metric, const Bits& dead,
                 const Bits& fresh)
    : store_(store), metric_(metric), dead_(dead), fresh_(fresh), copy_end_(store.slot_end()) {
  tree_.perm.reserve(store.size());
  tree_.box.Clear(metric);
}

int64_t Builder::EstimatedWork(const SampleStore& store, const CompiledMetric& metric) {
  const int dim = metric.dim;
  const int64_t n = static_cast<int64_t>(store.size());
  const int levels = LevelsFor(store.size());
  const int64_t nodes = (int64_t{1} << levels) - 1;
  return store.slot_end() + n * (3 * levels + 1 + (metric.periodic ? dim : 0)) + n / 2 * levels +
         nodes * kDimSamples * dim;
}

bool Builder::Step(int64_t budget) {
  while (budget > 0) {
    int64_t work;
    if (copying_) {
      work = Copy(budget);
    } else if (selecting_) {
      work = Select(budget);
    } else if (tasks_.empty()) {
      return true;
    } else {
      work = StartTask();
    }
    budget -= work;
    work_done_ += work;
  }
  return !copying_ && !selecting_ && tasks_.empty();
}

void Builder::BuildAll() {
  assert(work_done_ == 0);
  work_done_ += Copy(std::numeric_limits<int64_t>::max());
  struct KeySlot {
    double key;
    Slot slot;
  };
  std::vector<KeySlot> keys;
  while (!tasks_.empty()) {
    work_done_ += PopTask();
    const Slot count = task_.end - task_.begin;
    keys.resize(count);
    for (Slot i = 0; i < count; ++i) {
      const Slot s = tree_.perm[task_.begin + i];
      keys[i] = {store_.input(s)[dim_], s};
    }
    const Slot half = count / 2;
    std::nth_element(keys.begin(), keys.begin() + half, keys.end(),
                     [](const KeySlot& a, const KeySlot& b) { return a.key < b.key; });
    divlow_ = -kInf;
    for (Slot i = 0; i < half; ++i) divlow_ = std::max(divlow_, keys[i].key);
    divhigh_ = keys[half].key;
    Slot mid = half;
    if (divlow_ == divhigh_) {
      // Each side keeps at least a slot per leaf below it, so that no leaf is left empty.
      const Slot leaves_below = Slot{1} << (tree_.levels - task_.level - 1);
      mid = SplitOffTies(keys.data(), count, std::max(count / 4, leaves_below));
    }
    for (Slot i = 0; i < count; ++i) tree_.perm[task_.begin + i] = keys[i].slot;
    work_done_ += int64_t{count} * 3;
    median_ = task_.begin + mid;
    FinishTask();
  }
}

template <typename KeySlot>
Slot Builder::SplitOffTies(KeySlot* keys, Slot count, Slot min_side) {
  const Slot half = count / 2;
  const double v = keys[half].key;
  const Slot first = static_cast<Slot>(
      std::partition(keys, keys + half, [v](const KeySlot& k) { return k.key < v; }) - keys);
  const Slot last = static_cast<Slot>(
      std::partition(keys + half, keys + count, [v](const KeySlot& k) { return k.key == v; }) -
      keys);
  const bool first_ok = first >= min_side;
  const bool last_ok = count - last >= min_side;
  if (first_ok && (!last_ok || half - first <= last - half)) {
    divlow_ = -kInf;
    for (Slot i = 0; i < first; ++i) divlow_ = std::max(divlow_, keys[i].key);
    return first;  // divhigh_ stays v
  }
  if (last_ok) {
    divhigh_ = kInf;
    for (Slot i = last; i < count; ++i) divhigh_ = std::min(divhigh_, keys[i].key);
    return last;  // divlow_ stays v
  }
  return half;
}

size_t Builder::Bytes() const {
  return tree_.Bytes() + unreferenced_.capacity() * sizeof(Slot) + tasks_.capacity() * sizeof(Task);
}

int64_t Builder::Copy(int64_t budget) {
  // min(end, cursor + budget) without overflowing on an unlimited budget.
  const Slot stop = cursor_ + static_cast<Slot>(std::min<int64_t>(copy_end_ - cursor_, budget));
  const int64_t work = stop - cursor_;
  for (; cursor_ < stop; ++cursor_) {
    if (fresh_.Get(cursor_)) continue;
    if (dead_.Get(cursor_)) {
      unreferenced_.push_back(cursor_);
    } else if (store_.id(cursor_) != kNoId) {
      tree_.perm.push_back(cursor_);
      tree_.box.Extend(store_.input(cursor_));
    }
  }
  if (cursor_ == copy_end_) {
    copying_ = false;
    const size_t n = tree_.perm.size();
    tree_.levels = LevelsFor(n);
    tree_.num_nodes = (size_t{1} << tree_.levels) - 1;
    tree_.nodes.reset(new StaticTree::Node[tree_.num_nodes]);
    if (tree_.levels > 0) tasks_.push_back({0, 0, static_cast<Slot>(n), 0});
  }
  return std::max<int64_t>(work, 1);
}

int64_t Builder::StartTask() {
  const int64_t work = PopTask();
  median_ = task_.begin + (task_.end - task_.begin) / 2;
  lo_ = task_.begin;
  hi_ = task_.end - 1;
  selecting_ = true;
  StartPartition();
  return work;
}

int64_t Builder::PopTask() {
  task_ = tasks_.back();
  tasks_.pop_back();
  const Slot count = task_.end - task_.begin;
  const int samples = static_cast<int>(std::min<Slot>(count, kDimSamples));
  double best_spread = -1.0;
  for (int d = 0; d < metric_.dim; ++d) {
    double lo = kInf, hi = -kInf;
    for (int i = 0; i < samples; ++i) {
      const double v = store_.input(tree_.perm[task_.begin + size_t(count) * i / samples])[d];
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
    const double spread = (hi - lo) * metric_.scales[d];
    if (spread > best_spread) {
      best_spread = spread;
      dim_ = d;
    }
  }
  return int64_t{samples} * metric_.dim;
}

uint64_t Builder::NextRandom() {
  uint64_t z = (rng_ += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

void Builder::StartPartition() {
  const uint64_t span = uint64_t{hi_} - lo_ + 1;
  size_t c[3];
  for (size_t& ci : c) ci = lo_ + NextRandom() % span;
  auto key_less = [&](size_t a, size_t b) { return Key(a) < Key(b); };
  if (key_less(c[1], c[0])) std::swap(c[0], c[1]);
  if (key_less(c[2], c[1])) std::swap(c[1], c[2]);
  if (key_less(c[1], c[0])) std::swap(c[0], c[1]);
  std::swap(tree_.perm[lo_], tree_.perm[c[1]]);
  pivot_ = Key(lo_);
  i_ = lo_;
  j_ = hi_;
  phase_ = Phase::kAdvanceI;
}

int64_t Builder::Select(int64_t budget) {
  int64_t used = 0;
  while (used < budget) {
    if (phase_ == Phase::kScanLeft) return used + ScanLeft(budget - used);
    if (phase_ == Phase::kAdvanceI) {
      while (used < budget && Key(i_) < pivot_) ++i_, ++used;
      if (used >= budget) break;
      phase_ = Phase::kAdvanceJ;
    }
    if (phase_ == Phase::kAdvanceJ) {
      while (used < budget && Key(j_) > pivot_) --j_, ++used;
      if (used >= budget) break;
      phase_ = Phase::kSwap;
    }
    ++used;
    if (i_ < j_) {
      std::swap(tree_.perm[i_], tree_.perm[j_]);
      ++i_;
      --j_;
      phase_ = Phase::kAdvanceI;
      continue;
    }
    // [lo_, j_] <= pivot <= [j_ + 1, hi_]: keep the side holding the median.
    if (median_ <= j_) {
      hi_ = j_;
    } else {
      lo_ = j_ + 1;
    }
    if (lo_ >= hi_) {
      // The median is in place; divlow is the max of the left half, found by a scan.
      phase_ = Phase::kScanLeft;
      i_ = task_.begin;
      divlow_ = -kInf;
      continue;
    }
    StartPartition();
  }
  return std::max<int64_t>(used, 1);
}

int64_t Builder::ScanLeft(int64_t budget) {
  const Slot stop = i_ + static_cast<Slot>(std::min<int64_t>(median_ - i_, budget));
  const int64_t work = stop - i_;
  for (; i_ < stop; ++i_) divlow_ = std::max(divlow_, Key(i_));
  if (i_ == median_) {
    divhigh_ = Key(median_);
    FinishTask();
  }
  return std::max<int64_t>(work, 1);
}

void Builder::FinishTask() {
  selecting_ = false;
  tree_.nodes[task_.node] = {RoundUp(divlow_), RoundDown(divhigh_), static_cast<uint32_t>(dim_),
                             median_};
  if (task_.level + 1 < tree_.levels) {
    const uint32_t right = static_cast<uint32_t>(tree_.RightChild(task_.node, task_.level));
    tasks_.push_back({right, median_, task_.end, task_.level + 1});
    tasks_.push_back({task_.node + 1, task_.begin, median_, task_.level + 1});
  }
}

}  // namespace kd_tree_internal
}  // namespace dynamem
