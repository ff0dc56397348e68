// FaultVfs: the store tests' "disk that fails on demand", an SQLite VFS registered as the
// process's default that forwards everything to the real default VFS, except that while it is
// armed every write to a file fails with SQLITE_FULL (a full disk), and while it is slowed every
// write first sleeps (a disk that stalls). Connections opened after Install() go through it.
// Process-wide; every method is thread-safe.
#ifndef DYNAMEM_TESTS_SERVER_STORE_STORE_FAULT_VFS_H_
#define DYNAMEM_TESTS_SERVER_STORE_STORE_FAULT_VFS_H_

#include <chrono>

namespace dynamem::server::testing {

class FaultVfs {
 public:
  // Registers the VFS as the default (once per process) and returns it, disarmed.
  static FaultVfs& Install();

  void Arm();
  void Disarm();
  // Each write sleeps `per_write` first (0: none).
  void SlowDown(std::chrono::milliseconds per_write);
  // Writes refused since Install().
  int writes_failed() const;

 private:
  FaultVfs() = default;
};

// Arms the VFS for a scope.
class ScopedDiskFull {
 public:
  explicit ScopedDiskFull(FaultVfs& vfs) : vfs_(vfs) { vfs_.Arm(); }
  ~ScopedDiskFull() { vfs_.Disarm(); }
  ScopedDiskFull(const ScopedDiskFull&) = delete;
  ScopedDiskFull& operator=(const ScopedDiskFull&) = delete;

 private:
  FaultVfs& vfs_;
};

}  // namespace dynamem::server::testing

#endif  // DYNAMEM_TESTS_SERVER_STORE_STORE_FAULT_VFS_H_
