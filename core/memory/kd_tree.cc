#include "core/memory/kd_tree.h"

#include <algorithm>
#include <cassert>
#include <limits>
#include <utility>

#include "core/memory/kd_tree_internal.h"

namespace dynamem {
namespace kd_tree_internal {

bool NeedsRebuild(size_t live, size_t tombstones, size_t chained, size_t dynamic_size) {
  const double n = static_cast<double>(live);
  const bool tombstoned = tombstones > kMinPending && tombstones > kTombstoneFraction * n;
  const bool chains = chained > kChainedFraction * n && dynamic_size >= kChainRebuildFraction * n;
  return tombstoned || chains;
}

}  // namespace kd_tree_internal

bool PreferScan(int dim, size_t size, int k) {
  // Measured (BM_AutoRule, BM_Static): on trajectory data the tree wins from a few hundred
  // samples up even at d = 24 for K = 10, but at d = 24, K = 40, N = 1e4 the K-neighbour ball
  // overlaps so many cells that the scan wins; that happens when size is below ~8 K^2.
  if (size < 256) return true;
  return dim >= 20 && size < size_t{8} * k * k;
}

KdTree::KdTree(SampleStore* store, const CompiledMetric* metric)
    : store_(store),
      metric_(metric),
      main_(std::make_unique<StaticTree>()),
      active_(std::make_unique<DynamicTree>(*metric)),
      pending_(std::make_unique<DynamicTree>(*metric)),
      dead_(std::make_unique<Bits>()),
      fresh_(std::make_unique<Bits>()),
      unindexed_(std::make_unique<Bits>()) {}

KdTree::~KdTree() = default;

void KdTree::Insert(Slot slot) {
  assert(!dead_->Get(slot));
  if (deferred_) {
    unindexed_->Set(slot);
    last_mutation_work_ = 0;
    return;
  }
  IndexSlot(slot);
  AfterMutation();
}

void KdTree::IndexSlot(Slot slot) {
  fresh_->Set(slot);
  (builder_ != nullptr ? pending_ : active_)->Insert(*store_, *metric_, slot);
}

void KdTree::Remove(Slot slot) {
  if (deferred_) {
    last_mutation_work_ = 0;
    if (unindexed_->Get(slot)) {
      unindexed_->Clear(slot);
      store_->Release(slot);
    } else {
      dead_->Set(slot);  // in a tree: released by the Rebuild that ends the deferral
      ++tombstones_;
    }
    return;
  }
  // A slot of the dynamic tree that takes inserts leaves it at once and goes back to the store;
  // one that the main tree or a build in progress refers to is tombstoned.
  if (fresh_->Get(slot)) {
    (builder_ != nullptr ? pending_ : active_)->Erase(*store_, slot);
    fresh_->Clear(slot);
    store_->Release(slot);
  } else {
    dead_->Set(slot);
    ++tombstones_;
  }
  AfterMutation();
}

void KdTree::AfterMutation() {
  last_mutation_work_ = 0;
  if (builder_ != nullptr) {
    const int64_t before = builder_->work_done();
    const bool done = builder_->Step(step_budget_);
    last_mutation_work_ = builder_->work_done() - before;
    if (done) FinishBuild();
    return;
  }
  if (!kd_tree_internal::NeedsRebuild(store_->size(), tombstones_, active_->chained(),
                                      active_->size())) {
    return;
  }
  StartBuild();
  if (store_->size() < kd_tree_internal::kSyncBelow) {
    builder_->BuildAll();
    last_mutation_work_ = builder_->work_done();
    FinishBuild();
  } else {
    ++incremental_rebuilds_;
  }
}

void KdTree::StartBuild() {
  fresh_->ClearAll();  // active_'s slots are the snapshot's now
  builder_ = std::make_unique<Builder>(*store_, *metric_, *dead_, *fresh_);
  const int64_t work = Builder::EstimatedWork(*store_, *metric_);
  const int64_t mutations = std::max<int64_t>(1, store_->size() / kd_tree_internal::kBuildSpread);
  step_budget_ = std::max(kd_tree_internal::kMinStepBudget, work / mutations + 1);
}

void KdTree::FinishBuild() {
  *main_ = builder_->TakeTree();
  for (Slot s : builder_->unreferenced()) {
    dead_->Clear(s);
    store_->Release(s);
  }
  tombstones_ -= builder_->unreferenced().size();
  builder_.reset();
  active_->Clear(*metric_);
  std::swap(active_, pending_);
  ++rebuilds_;
}

void KdTree::DeferIndexing() {
  if (deferred_) return;
  if (builder_ != nullptr) {
    builder_->Step(std::numeric_limits<int64_t>::max());
    FinishBuild();
  }
  deferred_ = true;
}

void KdTree::InsertDeferred() {
  if (!deferred_) return;
  deferred_ = false;
  const std::unique_ptr<Bits> deferred = std::move(unindexed_);
  unindexed_ = std::make_unique<Bits>();
  // No build runs under a deferral (DeferIndexing finished any), and none may start until every
  // deferred slot is in the dynamic tree: a build's snapshot takes every live slot that is not
  // fresh, so one started part way through would also take the slots not inserted yet, which
  // would then sit in two trees. The rebuild rule is applied once, after the last insert.
  assert(builder_ == nullptr);
  store_->ForEachById([&](Slot s) {
    if (deferred->Get(s)) IndexSlot(s);
  });
  AfterMutation();
}

void KdTree::Rebuild() {
  if (builder_ != nullptr) {
    builder_->Step(std::numeric_limits<int64_t>::max());
    FinishBuild();
  }
  if (deferred_) {
    // The builder's snapshot takes every live slot from the store, the deferred ones included.
    deferred_ = false;
    unindexed_ = std::make_unique<Bits>();
  } else if (active_->size() == 0 && tombstones_ == 0) {
    return;
  }
  StartBuild();
  builder_->BuildAll();
  FinishBuild();
}

size_t KdTree::IndexBytes() const {
  return main_->Bytes() + active_->Bytes() + pending_->Bytes() + dead_->Bytes() + fresh_->Bytes() +
         unindexed_->Bytes() + (builder_ != nullptr ? builder_->Bytes() : 0);
}

KdTreeStats KdTree::stats() const {
  KdTreeStats s;
  s.rebuilds = rebuilds_;
  s.incremental_rebuilds = incremental_rebuilds_;
  s.main_size = main_->perm.size();
  s.dynamic_size = active_->size() + pending_->size();
  s.tombstones = tombstones_;
  s.building = builder_ != nullptr;
  s.main_first = main_first_.load(std::memory_order_relaxed);
  s.last_mutation_work = last_mutation_work_;
  s.step_budget = step_budget_;
  return s;
}

}  // namespace dynamem
