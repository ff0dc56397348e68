// LogMarks: the log size the store last acknowledged for each session, the checksum of the
// checkpoint it last acknowledged for each session, and the number of transactions it committed
// (its generation), kept outside the database in a small file beside
// it (`<db>.marks`), rewritten after every commit. SQLite's own copies (sessions.log_size, the
// generation table) live in the WAL with the rows: a damaged WAL frame drops every commit after
// it, rows and sizes together, and the shorter log reads as whole. The marks outlive that, so a
// log shorter than what was acknowledged, a checkpoint older than the one acknowledged, or a
// database behind its generation, is found at open instead of served (a checkpoint is compared
// only when the generation shows commits lost: marks written late lag the database).
//
// The file: a line "dynamem-marks 2", a line "generation N", a line "SESSION SIZE" per session,
// a line "checkpoint SESSION CHECKSUM" per session with a checkpoint mark, and a line
// "xxh3 HEX" over everything before it. A version-1 file (no checkpoint lines) reads as well. It is
// written to `<db>.marks.tmp` and renamed over the old one, mode 0600, without fsync: like a commit
// under synchronous=NORMAL it survives the death of the process, not a power loss.
// Thread-compatible: the Store serializes every call.
#ifndef DYNAMEM_SERVER_STORE_LOG_MARKS_H_
#define DYNAMEM_SERVER_STORE_LOG_MARKS_H_

#include <cstdint>
#include <optional>
#include <string>

#include "absl/container/btree_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dynamem::server {

class LogMarks {
 public:
  // The marks of the database at `db_path`; none when the file is missing (a new database).
  // DATA_LOSS naming the file when it is damaged: the caller may go on without marks.
  static absl::StatusOr<LogMarks> Load(const std::string& db_path);
  // Marks of `db_path` holding nothing (the file is written at the first Save).
  static LogMarks Empty(const std::string& db_path);

  // The acknowledged log size of `session`, if it has one.
  std::optional<int64_t> Get(int64_t session) const;
  void Set(int64_t session, int64_t size) { sizes_[session] = size; }
  // Erases the session's size and checkpoint marks.
  void Erase(int64_t session) {
    sizes_.erase(session);
    checkpoints_.erase(session);
  }
  // The checksum of the session's checkpoint acknowledged last (record_checksum.h), if any.
  std::optional<int64_t> GetCheckpoint(int64_t session) const;
  void SetCheckpoint(int64_t session, int64_t checksum) { checkpoints_[session] = checksum; }
  void EraseCheckpoint(int64_t session) { checkpoints_.erase(session); }
  const absl::btree_map<int64_t, int64_t>& checkpoints() const { return checkpoints_; }
  // The generation acknowledged last; 0 when the file is missing.
  int64_t generation() const { return generation_; }
  void set_generation(int64_t generation) { generation_ = generation; }
  const absl::btree_map<int64_t, int64_t>& sizes() const { return sizes_; }
  // Writes the file. An error names it.
  absl::Status Save() const;

  const std::string& path() const { return path_; }

 private:
  explicit LogMarks(std::string path) : path_(std::move(path)) {}

  std::string path_;
  int64_t generation_ = 0;
  absl::btree_map<int64_t, int64_t> sizes_;
  absl::btree_map<int64_t, int64_t> checkpoints_;
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_STORE_LOG_MARKS_H_
