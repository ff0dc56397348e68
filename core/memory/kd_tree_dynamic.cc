#include <algorithm>
#include <cassert>

#include "core/memory/kd_tree_internal.h"

namespace dynamem {
namespace kd_tree_internal {

DynamicTree::DynamicTree(const CompiledMetric& metric) : dim_(metric.dim), leaf_boxes_(2 * dim_) {
  box_.Clear(metric);
}

size_t DynamicTree::Bytes() const {
  return nodes_.Bytes() + leaves_.Bytes() + leaf_boxes_.Bytes() + box_.Bytes() +
         (free_nodes_.capacity() + free_leaves_.capacity()) * sizeof(int32_t);
}

void DynamicTree::Clear(const CompiledMetric& metric) {
  nodes_.clear();
  leaves_.clear();
  leaf_boxes_.clear();
  free_nodes_ = {};
  free_leaves_ = {};
  box_.Clear(metric);
  root_ = 0;
  size_ = 0;
  chained_ = 0;
}

void DynamicTree::Erase(const SampleStore& store, Slot slot) {
  [[maybe_unused]] const EraseResult result = Erase(store, store.input(slot), slot, &root_);
  assert(result != EraseResult::kNotFound);
  if (--size_ == 0) {
    // Keeps the box: Clear would need the metric, and an empty tree is never searched.
    nodes_.clear();
    leaves_.clear();
    leaf_boxes_.clear();
    free_nodes_ = {};
    free_leaves_ = {};
    root_ = 0;
    chained_ = 0;
  }
}

void DynamicTree::Insert(const SampleStore& store, const CompiledMetric& metric, Slot slot) {
  const double* x = store.input(slot);
  box_.Extend(x);
  if (size_++ == 0) {
    root_ = ~NewLeaf();
    Append(store, ~root_, slot);
    return;
  }
  Child* link = &root_;
  int depth = 0;
  while (*link >= 0) {
    Node& node = nodes_[*link];
    const double v = x[node.dim];
    bool left;
    if (v <= node.divlow) {
      left = true;
    } else if (v >= node.divhigh) {
      left = false;
    } else {
      left = v - node.divlow < node.divhigh - v;
      if (left) {
        node.divlow = RoundUp(v);
      } else {
        node.divhigh = RoundDown(v);
      }
    }
    link = left ? &node.left : &node.right;
    ++depth;
  }
  const int32_t leaf = ~*link;
  if (leaves_[leaf].count() < kDynLeafSize || leaves_[leaf].next >= 0 || depth >= kMaxDynDepth ||
      !Split(store, metric, link, slot)) {
    Append(store, leaf, slot);
  }
}

DynamicTree::EraseResult DynamicTree::Erase(const SampleStore& store, const double* x, Slot slot,
                                            Child* link) {
  if (*link < 0) return EraseFromLeaf(store, ~*link, slot);
  const int32_t index = *link;
  Node& node = nodes_[index];
  const double v = x[node.dim];
  for (Child* side : {&node.left, &node.right}) {
    if (side == &node.left ? !(v <= node.divlow) : !(v >= node.divhigh)) continue;
    const EraseResult result = Erase(store, x, slot, side);
    if (result == EraseResult::kNotFound) continue;
    if (result == EraseResult::kLeafEmptied) {
      free_leaves_.push_back(~*side);
      *link = side == &node.left ? node.right : node.left;
      free_nodes_.push_back(index);
    } else if (node.left < 0 && node.right < 0) {
      MergeLeaves(link);
    }
    return EraseResult::kErased;
  }
  return EraseResult::kNotFound;
}

void DynamicTree::MergeLeaves(Child* link) {
  const Node& node = nodes_[*link];
  Leaf& left = leaves_[~node.left];
  const Leaf& right = leaves_[~node.right];
  const int32_t left_count = left.count(), right_count = right.count();
  if (left.next >= 0 || right.next >= 0 || left_count + right_count > kMergeAtMost) return;
  float* box = leaf_boxes_.row(~node.left);
  const float* other = leaf_boxes_.row(~node.right);
  for (int d = 0; d < dim_; ++d) {
    box[d] = std::min(box[d], other[d]);
    box[dim_ + d] = std::max(box[dim_ + d], other[dim_ + d]);
  }
  std::copy_n(right.slots, right_count, left.slots + left_count);
  free_leaves_.push_back(~node.right);
  free_nodes_.push_back(*link);
  *link = node.left;
}

DynamicTree::EraseResult DynamicTree::EraseFromLeaf(const SampleStore& store, int32_t head,
                                                    Slot slot) {
  int32_t record = head, last = head, before_last = -1;
  int32_t at = -1, found_in = -1;
  for (; record >= 0; record = leaves_[record].next) {
    const Leaf& l = leaves_[record];
    for (int32_t i = 0; i < kDynLeafSize && at < 0; ++i) {
      if (l.slots[i] == slot) at = i, found_in = record;
    }
    if (l.next >= 0) before_last = record;
    last = record;
  }
  if (at < 0) return EraseResult::kNotFound;
  Leaf& tail = leaves_[last];
  const int32_t tail_end = tail.count() - 1;
  const Slot moved = tail.slots[tail_end];
  tail.slots[tail_end] = kNoSlot;
  if (found_in != last || at != tail_end) {
    leaves_[found_in].slots[at] = moved;
    if (found_in != head) ExtendLeafBox(found_in, store.input(moved));
  }
  if (last != head) {
    --chained_;
    if (tail_end == 0) {
      leaves_[before_last].next = -1;
      free_leaves_.push_back(last);
    }
  }
  return leaves_[head].slots[0] == kNoSlot ? EraseResult::kLeafEmptied : EraseResult::kErased;
}

int32_t DynamicTree::NewLeaf() {
  int32_t leaf;
  if (!free_leaves_.empty()) {
    leaf = free_leaves_.back();
    free_leaves_.pop_back();
  } else {
    leaves_.push_back(Leaf{});
    leaf_boxes_.push_back();
    leaf = static_cast<int32_t>(leaves_.size() - 1);
  }
  leaves_[leaf].Clear();
  ClearBox(leaf_boxes_.row(leaf));
  return leaf;
}

DynamicTree::Child DynamicTree::NewNode(const Node& node) {
  if (free_nodes_.empty()) {
    nodes_.push_back(node);
    return static_cast<Child>(nodes_.size() - 1);
  }
  const Child index = free_nodes_.back();
  free_nodes_.pop_back();
  nodes_[index] = node;
  return index;
}

void DynamicTree::ClearBox(float* box) const {
  std::fill_n(box, dim_, std::numeric_limits<float>::infinity());
  std::fill_n(box + dim_, dim_, -std::numeric_limits<float>::infinity());
}

void DynamicTree::ExtendLeafBox(int32_t leaf, const double* x) {
  float* box = leaf_boxes_.row(leaf);
  for (int d = 0; d < dim_; ++d) {
    box[d] = std::min(box[d], RoundDown(x[d]));
    box[dim_ + d] = std::max(box[dim_ + d], RoundUp(x[d]));
  }
}

void DynamicTree::Append(const SampleStore& store, int32_t leaf, Slot slot) {
  const double* x = store.input(slot);
  ExtendLeafBox(leaf, x);
  const int32_t head = leaf;
  while (leaves_[leaf].slots[kDynLeafSize - 1] != kNoSlot) {
    if (leaves_[leaf].next < 0) {
      const int32_t added = NewLeaf();
      leaves_[leaf].next = added;
    }
    leaf = leaves_[leaf].next;
  }
  if (leaf != head) {
    ExtendLeafBox(leaf, x);
    ++chained_;
  }
  leaves_[leaf].slots[leaves_[leaf].count()] = slot;
}

bool DynamicTree::Split(const SampleStore& store, const CompiledMetric& metric, Child* link,
                        Slot slot) {
  Slot slots[kDynLeafSize + 1];
  const int32_t leaf = ~*link;
  std::copy_n(leaves_[leaf].slots, kDynLeafSize, slots);
  slots[kDynLeafSize] = slot;
  int best_dim = 0;
  double best_spread = 0.0;
  for (int d = 0; d < metric.dim; ++d) {
    double lo = kInf, hi = -kInf;
    for (Slot s : slots) {
      lo = std::min(lo, store.input(s)[d]);
      hi = std::max(hi, store.input(s)[d]);
    }
    const double spread = (hi - lo) * metric.scales[d];
    if (spread > best_spread) {
      best_spread = spread;
      best_dim = d;
    }
  }
  if (!(best_spread > 0.0)) return false;
  double keys[kDynLeafSize + 1];
  for (int i = 0; i <= kDynLeafSize; ++i) keys[i] = store.input(slots[i])[best_dim];
  std::sort(keys, keys + kDynLeafSize + 1);
  double split = keys[kDynLeafSize / 2];
  // Both sides must be non-empty: left holds values < split, right values >= split.
  if (split == keys[0]) split = *std::upper_bound(keys, keys + kDynLeafSize + 1, keys[0]);

  const int32_t right_leaf = NewLeaf();
  leaves_[leaf].Clear();
  ClearBox(leaf_boxes_.row(leaf));
  int32_t count[2] = {0, 0};
  for (Slot s : slots) {
    const bool right = !(store.input(s)[best_dim] < split);
    const int32_t target = right ? right_leaf : leaf;
    leaves_[target].slots[count[right]++] = s;
    ExtendLeafBox(target, store.input(s));
  }
  const double divlow = *(std::lower_bound(keys, keys + kDynLeafSize + 1, split) - 1);
  *link = NewNode(
      {RoundUp(divlow), RoundDown(split), ~leaf, ~right_leaf, static_cast<uint32_t>(best_dim)});
  return true;
}

}  // namespace kd_tree_internal
}  // namespace dynamem
