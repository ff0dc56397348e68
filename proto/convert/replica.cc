#include "proto/convert/replica.h"

#include <zlib.h>

#include "absl/strings/str_cat.h"
#include "proto/convert/status_details.h"

namespace dynamem {

uint32_t Crc32Of(absl::string_view name) {
  return static_cast<uint32_t>(
      crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(name.data()), name.size()));
}

absl::Status CheckReplicaPlace(const ReplicaPlace& place, absl::string_view count_field,
                               absl::string_view index_field, bool allow_leaving) {
  if (place.count < 1 || place.count > kMaxReplicas) {
    return InvalidField(count_field,
                        absl::StrCat("must be in [1, ", kMaxReplicas, "], got ", place.count));
  }
  if (place.index > place.count || (place.index == place.count && !allow_leaving)) {
    return InvalidField(index_field, absl::StrCat("must be below ", count_field,
                                                  allow_leaving ? " or equal to it" : "", " (",
                                                  place.count, "), got ", place.index));
  }
  return absl::OkStatus();
}

}  // namespace dynamem
