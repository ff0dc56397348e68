// ThreadSanitizer's view of Abseil's locks, for a DYNAMEM_TSAN build over Debian's Abseil.
//
// Debian's libabsl_synchronization is not built with ThreadSanitizer, so absl::Mutex, CondVar
// and Notification synchronize in code TSan does not see, and every access that they order looks
// like a race. This library, linked into every target of a DYNAMEM_TSAN build ahead of Abseil,
// interposes those functions (for dynamem's calls and gRPC's alike): each calls the library's
// own definition (dlsym RTLD_NEXT) between the annotations of <sanitizer/tsan_interface.h> that
// an instrumented Abseil would make itself. Thread-safe; holds no state beyond the resolved
// function addresses.
#include <dlfcn.h>
#include <sanitizer/tsan_interface.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "absl/base/options.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"

namespace {

#define DYNAMEM_TSAN_STR2(x) #x
#define DYNAMEM_TSAN_STR(x) DYNAMEM_TSAN_STR2(x)

// Abseil's definition of absl::<inline namespace>::<tail> (tail mangled), e.g. tail
// "5Mutex4LockEv"; constant members open with "_ZNK" instead of "_ZN".
template <typename Fn>
Fn Real(const char* open, const char* tail) {
  const std::string ns = DYNAMEM_TSAN_STR(ABSL_OPTION_INLINE_NAMESPACE_NAME);
  const std::string name = std::string(open) + "4absl" + std::to_string(ns.size()) + ns + tail;
  void* fn = dlsym(RTLD_NEXT, name.c_str());
  if (fn == nullptr) {
    std::fprintf(stderr, "tsan_absl_sync: %s not found in Abseil\n", name.c_str());
    std::abort();
  }
  return reinterpret_cast<Fn>(fn);
}

constexpr unsigned kRead = __tsan_mutex_read_lock;
constexpr unsigned kTry = __tsan_mutex_try_lock;
constexpr unsigned kTryFailed = __tsan_mutex_try_lock | __tsan_mutex_try_lock_failed;

// Abseil's functions call each other (AwaitWithTimeout calls AwaitWithDeadline, a Notification
// locks its Mutex), through the interposed symbols too: only the outermost call on a thread, the
// one dynamem or gRPC made, is annotated.
thread_local int nesting = 0;
class Call {
 public:
  Call() : outermost_(nesting++ == 0) {}
  ~Call() { --nesting; }
  Call(const Call&) = delete;
  Call& operator=(const Call&) = delete;
  bool outermost() const { return outermost_; }

 private:
  const bool outermost_;
};

// A call of `real` that returns with `mu` held, having waited for it.
template <typename Fn>
auto Locking(void* mu, unsigned flags, Fn real) {
  const Call call;
  if (!call.outermost()) return real();
  __tsan_mutex_pre_lock(mu, flags);
  auto result = real();
  __tsan_mutex_post_lock(mu, flags, 0);
  return result;
}

// A call of `real` that releases `mu` while it waits and holds it again on return (Await,
// CondVar::Wait): to TSan an unlock, then a lock.
template <typename Fn>
auto Waiting(void* mu, Fn real) {
  const Call call;
  if (!call.outermost()) return real();
  __tsan_mutex_pre_unlock(mu, 0);
  __tsan_mutex_post_unlock(mu, 0);
  __tsan_mutex_pre_lock(mu, 0);
  auto result = real();
  __tsan_mutex_post_lock(mu, 0, 0);
  return result;
}

// A call of `real` that releases `mu` (flags: __tsan_mutex_read_lock for a reader).
template <typename Fn>
void Unlocking(void* mu, unsigned flags, Fn real) {
  const Call call;
  if (!call.outermost()) return real();
  __tsan_mutex_pre_unlock(mu, flags);
  real();
  __tsan_mutex_post_unlock(mu, flags);
}

// A try-lock: `real` returns whether it took `mu`.
template <typename Fn>
bool TryLocking(void* mu, unsigned flags, Fn real) {
  const Call call;
  if (!call.outermost()) return real();
  __tsan_mutex_pre_lock(mu, flags | kTry);
  const bool locked = real();
  __tsan_mutex_post_lock(mu, flags | (locked ? kTry : kTryFailed), 0);
  return locked;
}

// Whether `code` lies in one of gRPC's libraries (libgrpc, libgrpc++, libgpr).
bool InGrpc(void* code) {
  Dl_info info;
  if (dladdr(code, &info) == 0 || info.dli_fname == nullptr) return false;
  const char* slash = std::strrchr(info.dli_fname, '/');
  const char* file = slash == nullptr ? info.dli_fname : slash + 1;
  return std::strncmp(file, "libgrpc", 7) == 0 || std::strncmp(file, "libgpr.", 7) == 0;
}

}  // namespace

namespace absl {
ABSL_NAMESPACE_BEGIN

// TSan takes a mutex's destruction for a write, to catch a destruction that races with a last
// Unlock. gRPC destroys its mutexes once a reference count kept in its own, uninstrumented code
// drops to zero, which orders that Unlock before the destruction where TSan cannot see it: for a
// caller in gRPC's libraries the destruction is not announced (the mutex's state goes with its
// memory, when that is freed).
Mutex::~Mutex() {
  static const auto real = Real<void (*)(Mutex*)>("_ZN", "5MutexD1Ev");
  if (!InGrpc(__builtin_return_address(0))) __tsan_mutex_destroy(this, 0);
  real(this);
}

void Mutex::Lock() {
  static const auto real = Real<void (*)(Mutex*)>("_ZN", "5Mutex4LockEv");
  Locking(this, 0, [&] { return (real(this), 0); });
}

void Mutex::ReaderLock() {
  static const auto real = Real<void (*)(Mutex*)>("_ZN", "5Mutex10ReaderLockEv");
  Locking(this, kRead, [&] { return (real(this), 0); });
}

bool Mutex::TryLock() {
  static const auto real = Real<bool (*)(Mutex*)>("_ZN", "5Mutex7TryLockEv");
  return TryLocking(this, 0, [&] { return real(this); });
}

bool Mutex::ReaderTryLock() {
  static const auto real = Real<bool (*)(Mutex*)>("_ZN", "5Mutex13ReaderTryLockEv");
  return TryLocking(this, kRead, [&] { return real(this); });
}

void Mutex::Unlock() {
  static const auto real = Real<void (*)(Mutex*)>("_ZN", "5Mutex6UnlockEv");
  Unlocking(this, 0, [&] { real(this); });
}

void Mutex::ReaderUnlock() {
  static const auto real = Real<void (*)(Mutex*)>("_ZN", "5Mutex12ReaderUnlockEv");
  Unlocking(this, kRead, [&] { real(this); });
}

void Mutex::LockWhen(const Condition& cond) {
  static const auto real =
      Real<void (*)(Mutex*, const Condition&)>("_ZN", "5Mutex8LockWhenERKNS0_9ConditionE");
  Locking(this, 0, [&] { return (real(this, cond), 0); });
}

void Mutex::ReaderLockWhen(const Condition& cond) {
  static const auto real =
      Real<void (*)(Mutex*, const Condition&)>("_ZN", "5Mutex14ReaderLockWhenERKNS0_9ConditionE");
  Locking(this, kRead, [&] { return (real(this, cond), 0); });
}

bool Mutex::LockWhenWithTimeout(const Condition& cond, Duration timeout) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Duration)>(
      "_ZN", "5Mutex19LockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  return Locking(this, 0, [&] { return real(this, cond, timeout); });
}

bool Mutex::LockWhenWithDeadline(const Condition& cond, Time deadline) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Time)>(
      "_ZN", "5Mutex20LockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  return Locking(this, 0, [&] { return real(this, cond, deadline); });
}

void Mutex::Await(const Condition& cond) {
  static const auto real =
      Real<void (*)(Mutex*, const Condition&)>("_ZN", "5Mutex5AwaitERKNS0_9ConditionE");
  Waiting(this, [&] { return (real(this, cond), 0); });
}

bool Mutex::AwaitWithTimeout(const Condition& cond, Duration timeout) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Duration)>(
      "_ZN", "5Mutex16AwaitWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  return Waiting(this, [&] { return real(this, cond, timeout); });
}

bool Mutex::AwaitWithDeadline(const Condition& cond, Time deadline) {
  static const auto real = Real<bool (*)(Mutex*, const Condition&, Time)>(
      "_ZN", "5Mutex17AwaitWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  return Waiting(this, [&] { return real(this, cond, deadline); });
}

void CondVar::Wait(Mutex* mu) {
  static const auto real = Real<void (*)(CondVar*, Mutex*)>("_ZN", "7CondVar4WaitEPNS0_5MutexE");
  Waiting(mu, [&] { return (real(this, mu), 0); });
}

bool CondVar::WaitWithTimeout(Mutex* mu, Duration timeout) {
  static const auto real = Real<bool (*)(CondVar*, Mutex*, Duration)>(
      "_ZN", "7CondVar15WaitWithTimeoutEPNS0_5MutexENS0_8DurationE");
  return Waiting(mu, [&] { return real(this, mu, timeout); });
}

bool CondVar::WaitWithDeadline(Mutex* mu, Time deadline) {
  static const auto real = Real<bool (*)(CondVar*, Mutex*, Time)>(
      "_ZN", "7CondVar16WaitWithDeadlineEPNS0_5MutexENS0_4TimeE");
  return Waiting(mu, [&] { return real(this, mu, deadline); });
}

// A notification orders what happened before Notify before what follows a wait that saw it.
void Notification::Notify() {
  static const auto real = Real<void (*)(Notification*)>("_ZN", "12Notification6NotifyEv");
  const Call call;
  if (call.outermost()) __tsan_release(this);
  real(this);
}

void Notification::WaitForNotification() const {
  static const auto real =
      Real<void (*)(const Notification*)>("_ZNK", "12Notification19WaitForNotificationEv");
  const Call call;
  real(this);
  if (call.outermost()) __tsan_acquire(const_cast<Notification*>(this));
}

bool Notification::WaitForNotificationWithTimeout(Duration timeout) const {
  static const auto real = Real<bool (*)(const Notification*, Duration)>(
      "_ZNK", "12Notification30WaitForNotificationWithTimeoutENS0_8DurationE");
  const Call call;
  const bool notified = real(this, timeout);
  if (notified && call.outermost()) __tsan_acquire(const_cast<Notification*>(this));
  return notified;
}

bool Notification::WaitForNotificationWithDeadline(Time deadline) const {
  static const auto real = Real<bool (*)(const Notification*, Time)>(
      "_ZNK", "12Notification31WaitForNotificationWithDeadlineENS0_4TimeE");
  const Call call;
  const bool notified = real(this, deadline);
  if (notified && call.outermost()) __tsan_acquire(const_cast<Notification*>(this));
  return notified;
}

ABSL_NAMESPACE_END
}  // namespace absl
