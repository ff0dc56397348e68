// DurableFile: a file written whole or not at all, and on disk once committed: the bytes go to
// PATH.tmp, and Commit fsyncs it, renames it to PATH and fsyncs the folder, so that neither a
// crash of the writer nor a power loss leaves PATH half-written (it is the new file or what it
// was). Used for backups (Client::Backup) and dynamemd's replica record.
//
// Ownership: owns its file descriptor; an uncommitted temporary file is removed by the
// destructor. Thread safety: thread-compatible.
#ifndef DYNAMEM_CLIENT_LIB_DURABLE_FILE_H_
#define DYNAMEM_CLIENT_LIB_DURABLE_FILE_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace dynamem {

class DurableFile {
 public:
  // Creates PATH.tmp (mode 0600: a backup holds every session). PERMISSION_DENIED naming it.
  static absl::StatusOr<std::unique_ptr<DurableFile>> Create(const std::string& path);
  ~DurableFile();
  DurableFile(const DurableFile&) = delete;
  DurableFile& operator=(const DurableFile&) = delete;

  // RESOURCE_EXHAUSTED on a full disk, else PERMISSION_DENIED; the messages name the file.
  absl::Status Append(absl::string_view bytes);
  // fsync, rename into place, fsync of the folder.
  absl::Status Commit();

 private:
  DurableFile(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  std::string temp_path() const { return path_ + ".tmp"; }

  std::string path_;
  int fd_;
  bool committed_ = false;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_DURABLE_FILE_H_
