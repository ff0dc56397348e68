// CheckStrings: proto3 strings must be UTF-8, and gRPC's server refuses a request carrying
// anything else before dynamemd sees it, answering UNIMPLEMENTED with no message (on a stream
// it looks like the end of the stream). The client library checks the string fields of what it
// sends first, so that a session name or client id in another encoding is an INVALID_ARGUMENT
// naming the field. Internal to client/lib. Pure and thread-safe.
#ifndef DYNAMEM_CLIENT_LIB_REQUEST_CHECK_H_
#define DYNAMEM_CLIENT_LIB_REQUEST_CHECK_H_

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "google/protobuf/message.h"

namespace dynamem {

// Whether `text` is well-formed UTF-8 (no overlong forms, surrogates or code points past
// U+10FFFF), as protobuf's parser requires.
bool IsUtf8(absl::string_view text);

// OK, or INVALID_ARGUMENT naming the first string field of `message` (nested fields by their
// path, e.g. "session.name") that is not UTF-8. Bytes fields are not checked.
absl::Status CheckStrings(const google::protobuf::Message& message);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LIB_REQUEST_CHECK_H_
