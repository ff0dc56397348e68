#include "server/service/replica_record.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/lib/durable_file.h"

namespace dynamem::server {
namespace {

constexpr char kFirstLine[] = "dynamem-replica 1";

std::string RecordPath(const std::string& db_path) { return absl::StrCat(db_path, ".replica"); }

// "KEY COUNT INDEX" into `place`; false when the line is otherwise.
bool ParsePlace(absl::string_view line, absl::string_view key, ReplicaPlace* place) {
  std::vector<absl::string_view> fields = absl::StrSplit(line, ' ');
  return fields.size() == 3 && fields[0] == key && absl::SimpleAtoi(fields[1], &place->count) &&
         absl::SimpleAtoi(fields[2], &place->index);
}

absl::Status Io(absl::string_view what, const std::string& path) {
  return absl::UnavailableError(absl::StrCat(what, " ", path, ": ", std::strerror(errno)));
}

}  // namespace

absl::StatusOr<std::optional<ReplicaRecord>> LoadReplicaRecord(const std::string& db_path) {
  const std::string path = RecordPath(db_path);
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (errno == ENOENT) return std::nullopt;
    return Io("cannot read", path);
  }
  std::stringstream content;
  content << in.rdbuf();
  const std::string text = content.str();
  const std::vector<absl::string_view> lines = absl::StrSplit(text, '\n', absl::SkipEmpty());
  ReplicaRecord record;
  if (lines.size() != 3 || lines[0] != kFirstLine ||
      !ParsePlace(lines[1], "place", &record.place) ||
      !ParsePlace(lines[2], "flags", &record.flags) ||
      !CheckReplicaPlace(record.place, "place", "place", /*allow_leaving=*/true).ok() ||
      !CheckReplicaPlace(record.flags, "flags", "flags").ok()) {
    return absl::DataLossError(absl::StrCat(path, " is damaged (expected \"", kFirstLine,
                                            "\", \"place COUNT INDEX\", \"flags COUNT INDEX\")"));
  }
  return record;
}

absl::Status SaveReplicaRecord(const std::string& db_path, const ReplicaRecord& record) {
  absl::StatusOr<std::unique_ptr<DurableFile>> file = DurableFile::Create(RecordPath(db_path));
  if (!file.ok()) return file.status();
  if (absl::Status s = (*file)->Append(
          absl::StrCat(kFirstLine, "\nplace ", record.place.count, " ", record.place.index,
                       "\nflags ", record.flags.count, " ", record.flags.index, "\n"));
      !s.ok()) {
    return s;
  }
  return (*file)->Commit();
}

absl::Status RemoveReplicaRecord(const std::string& db_path) {
  const std::string path = RecordPath(db_path);
  if (::unlink(path.c_str()) != 0 && errno != ENOENT) return Io("cannot remove", path);
  return absl::OkStatus();
}

absl::StatusOr<ReplicaPlace> StartingPlace(const std::string& db_path, const ReplicaPlace& flags) {
  absl::StatusOr<std::optional<ReplicaRecord>> record = LoadReplicaRecord(db_path);
  if (!record.ok()) return record.status();
  if (!record->has_value()) return flags;
  if ((*record)->flags.count == flags.count && (*record)->flags.index == flags.index) {
    return (*record)->place;
  }
  if (absl::Status s = RemoveReplicaRecord(db_path); !s.ok()) return s;
  return flags;
}

}  // namespace dynamem::server
