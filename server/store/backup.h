// Backups of the store's database file: a consistent copy made while the daemon serves (SQLite's
// online backup API, sqlite3_backup_*), and the installation of such a copy as the database of a
// daemon that is not running (dynamemd --restore_backup). Pure C++ over SQLite; no gRPC.
//
// Ownership: each function opens and closes its own SQLite connections; nothing is kept.
// Thread safety: BackupDatabase may run on any thread while a Store serves the same file (it reads
// through a connection of its own, in one read transaction, so the Store's writers go on);
// InstallBackup must be the only user of `db_path`.
#ifndef DYNAMEM_SERVER_STORE_BACKUP_H_
#define DYNAMEM_SERVER_STORE_BACKUP_H_

#include <string>

#include "absl/status/status.h"

namespace dynamem::server {

// Copies the database `source` (every committed transaction, its WAL included) into a new file
// `dest` (replaced if it exists) as of one moment: every transaction committed before the call
// is in the copy, none that commits during it is in part. The copy is a self-contained database
// file (no -wal beside it). Errors name the file; RESOURCE_EXHAUSTED when `dest`'s disk is full.
absl::Status BackupDatabase(const std::string& source, const std::string& dest);

// Installs the backup file `backup` as the database `db_path`: checks that it is a dynamem
// database that passes PRAGMA quick_check (DATA_LOSS naming the file and the first finding;
// FAILED_PRECONDITION when it is not a dynamem database), copies it beside `db_path`, fsyncs
// it, removes db_path's stale -wal and -shm and renames the copy over `db_path`, then fsyncs
// the folder: afterwards `db_path` is the backup, whole, or (after a crash) still what it was.
// FAILED_PRECONDITION naming `db_path` when a process has that database open (a running
// daemon): it is never replaced under one.
absl::Status InstallBackup(const std::string& backup, const std::string& db_path);

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_STORE_BACKUP_H_
