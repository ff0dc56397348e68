// A test over a real Store and SessionManager on a database in the test's own folder, in
// process: Open makes both (again after a Close, as a restart would), Close drops the manager
// and then the store. Owns the folder; removes it at the end unless the test failed.
#ifndef DYNAMEM_TESTS_TESTING_MANAGER_TEST_H_
#define DYNAMEM_TESTS_TESTING_MANAGER_TEST_H_

#include <filesystem>
#include <memory>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "gtest/gtest.h"
#include "server/session/session_manager.h"
#include "server/store/store.h"
#include "tests/testing/test_dir.h"

namespace dynamem::testing {

class ManagerTest : public ::testing::Test {
 protected:
  // `prefix` names the test's folder (TestDir).
  explicit ManagerTest(const std::string& prefix) : dir_(TestDir(prefix)) {}
  void TearDown() override {
    Close();
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  void Open() {
    server::StoreOptions options;
    options.path = db();
    absl::StatusOr<std::unique_ptr<server::Store>> store = server::Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
    absl::StatusOr<std::unique_ptr<server::SessionManager>> manager =
        server::SessionManager::Open(store_.get(), manager_options_);
    ASSERT_TRUE(manager.ok()) << manager.status();
    manager_ = *std::move(manager);
  }
  void Close() {
    manager_.reset();
    store_.reset();
  }
  std::string db() const { return dir_ + "/dynamem.db"; }

  const std::string dir_;
  server::SessionManagerOptions manager_options_;  // what Open gives the manager
  std::unique_ptr<server::Store> store_;
  std::unique_ptr<server::SessionManager> manager_;
};

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_MANAGER_TEST_H_
