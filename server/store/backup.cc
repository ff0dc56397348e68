#include "server/store/backup.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "server/store/schema.h"
#include "server/store/sqlite.h"

namespace dynamem::server {
namespace {

using sqlite::Connection;

absl::Status ErrnoError(absl::string_view what, const std::string& path) {
  const int error = errno;
  const std::string text = absl::StrCat(what, " ", path, ": ", std::strerror(error));
  return error == ENOSPC || error == EDQUOT ? absl::ResourceExhaustedError(text)
                                            : absl::FailedPreconditionError(text);
}

std::string FolderOf(const std::string& path) {
  const size_t slash = path.rfind('/');
  if (slash == std::string::npos) return ".";
  return slash == 0 ? "/" : path.substr(0, slash);
}

absl::Status FsyncPath(const std::string& path, int flags) {
  const int fd = open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return ErrnoError("opening", path);
  const int rc = fsync(fd);
  close(fd);
  return rc == 0 ? absl::OkStatus() : ErrnoError("fsync of", path);
}

// Copies the bytes of `from` into a new file `to` and fsyncs it.
absl::Status CopyFile(const std::string& from, const std::string& to) {
  const int in = open(from.c_str(), O_RDONLY | O_CLOEXEC);
  if (in < 0) return ErrnoError("opening", from);
  const int out = open(to.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (out < 0) {
    absl::Status status = ErrnoError("creating", to);
    close(in);
    return status;
  }
  absl::Status status;
  char buffer[1 << 16];
  for (;;) {
    const ssize_t n = read(in, buffer, sizeof(buffer));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      status = ErrnoError("reading", from);
      break;
    }
    if (n == 0) break;
    for (ssize_t done = 0; done < n && status.ok();) {
      const ssize_t w = write(out, buffer + done, n - done);
      if (w < 0 && errno == EINTR) continue;
      if (w < 0) status = ErrnoError("writing", to);
      if (w > 0) done += w;
    }
    if (!status.ok()) break;
  }
  if (status.ok() && fsync(out) != 0) status = ErrnoError("fsync of", to);
  close(in);
  if (close(out) != 0 && status.ok()) status = ErrnoError("closing", to);
  return status;
}

// A dynamem database that passes PRAGMA quick_check, or why not.
absl::Status CheckDatabase(const std::string& path, const std::string& name) {
  absl::StatusOr<std::unique_ptr<Connection>> db = Connection::Open(path, 0);
  if (!db.ok()) return db.status();
  absl::StatusOr<int64_t> id = (*db)->QueryInt("PRAGMA application_id", "reading " + name);
  if (!id.ok()) return id.status();
  if (*id != kApplicationId) {
    return absl::FailedPreconditionError(absl::StrCat(name, " is not a dynamem database"));
  }
  absl::StatusOr<sqlite3_stmt*> check = (*db)->Prepare("PRAGMA quick_check(1)");
  if (!check.ok()) return check.status();
  sqlite::Statement statement(*check);
  absl::StatusOr<bool> row = statement.Step(absl::StrCat("checking ", name));
  if (!row.ok()) return row.status();
  const std::string finding = *row ? statement.ColumnString(0) : "no answer";
  if (finding != "ok") {
    return absl::DataLossError(absl::StrCat(name, " fails PRAGMA quick_check: ", finding));
  }
  return absl::OkStatus();
}

// Takes the database `path` from no other process (FAILED_PRECONDITION when one has it open),
// and closes it: the last connection to close checkpoints the WAL into the file and deletes it,
// so nothing of the old database is left in a -wal file that the backup would inherit.
absl::Status TakeUnused(const std::string& path) {
  if (access(path.c_str(), F_OK) != 0) return absl::OkStatus();
  absl::StatusOr<std::unique_ptr<Connection>> db = Connection::Open(path, 0);
  if (!db.ok()) return db.status();
  // Every connection to a WAL database holds a shared lock on the file while it is open: an
  // exclusive lock is refused while a daemon runs on it.
  absl::Status status = (*db)->Exec("PRAGMA locking_mode=EXCLUSIVE; BEGIN EXCLUSIVE; COMMIT",
                                    absl::StrCat("locking ", path));
  if (status.code() == absl::StatusCode::kUnavailable) {
    return absl::FailedPreconditionError(absl::StrCat(
        path, " is in use by another process (a running dynamemd?): stop it before restoring"));
  }
  if (!status.ok()) return status;
  absl::StatusOr<int64_t> id = (*db)->QueryInt("PRAGMA application_id", "reading " + path);
  if (!id.ok()) return id.status();
  if (*id != kApplicationId && *id != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, " is another application's database: not replaced"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status BackupDatabase(const std::string& source, const std::string& dest) {
  if (std::remove(dest.c_str()) != 0 && errno != ENOENT) return ErrnoError("removing", dest);
  absl::StatusOr<std::unique_ptr<Connection>> from = Connection::Open(source, 30000);
  if (!from.ok()) return from.status();
  absl::StatusOr<std::unique_ptr<Connection>> to = Connection::Open(dest, 0);
  if (!to.ok()) return to.status();
  sqlite3_backup* backup = sqlite3_backup_init((*to)->db(), "main", (*from)->db(), "main");
  if (backup == nullptr) {
    return (*to)->Error(sqlite3_errcode((*to)->db()), absl::StrCat("backing up to ", dest));
  }
  // Every page in one step, so in one read transaction of the source: a copy of one moment. In
  // WAL mode the Store's writers go on meanwhile (a backup stepped in parts would restart
  // whenever another connection writes).
  int rc;
  do {
    rc = sqlite3_backup_step(backup, -1);
    if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) sqlite3_sleep(10);
  } while (rc == SQLITE_OK || rc == SQLITE_BUSY || rc == SQLITE_LOCKED);
  const int finished = sqlite3_backup_finish(backup);
  if (rc != SQLITE_DONE) return (*to)->Error(rc, absl::StrCat("backing ", source, " up to ", dest));
  if (finished != SQLITE_OK) {
    return (*to)->Error(finished, absl::StrCat("backing ", source, " up to ", dest));
  }
  // The copy keeps the source's WAL mode; a self-contained file is easier to move: rollback
  // journal until it is installed (a Store switches it back to WAL at open).
  return (*to)->Exec("PRAGMA journal_mode=DELETE", absl::StrCat("finishing ", dest));
}

absl::Status InstallBackup(const std::string& backup, const std::string& db_path) {
  if (access(backup.c_str(), R_OK) != 0) return ErrnoError("reading", backup);
  if (absl::Status s = TakeUnused(db_path); !s.ok()) return s;
  const std::string staged = db_path + ".restoring";
  for (const std::string& leftover : {staged, staged + "-wal", staged + "-shm"}) {
    std::remove(leftover.c_str());
  }
  if (absl::Status s = CopyFile(backup, staged); !s.ok()) return s;
  if (absl::Status s = CheckDatabase(staged, backup); !s.ok()) {
    std::remove(staged.c_str());
    return s;
  }
  // The replaced database's acknowledged log sizes (log_marks.h) do not describe the backup:
  // kept, they would read as commits the backup lost.
  for (const std::string& stale : {db_path + "-wal", db_path + "-shm", db_path + ".marks"}) {
    if (std::remove(stale.c_str()) != 0 && errno != ENOENT) return ErrnoError("removing", stale);
  }
  if (std::rename(staged.c_str(), db_path.c_str()) != 0) {
    return ErrnoError(absl::StrCat("renaming ", staged, " to"), db_path);
  }
  return FsyncPath(FolderOf(db_path), O_RDONLY | O_DIRECTORY);
}

}  // namespace dynamem::server
