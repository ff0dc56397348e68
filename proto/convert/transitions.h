// Core's Transition to and from its API message, dynamem.v1.Transition. Copies only: sizes and
// values are the caller's to check (a session does, naming the request's fields). Pure
// functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_TRANSITIONS_H_
#define DYNAMEM_PROTO_CONVERT_TRANSITIONS_H_

#include <vector>

#include "core/rl/transition.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem {

// A value this build does not know reads as Ending::kUnsaid (an older server, a newer client).
Ending FromProto(v1::Ending in);
v1::Ending ToProto(Ending ending);
Transition FromProto(const v1::Transition& in);
void ToProto(const Transition& t, v1::Transition* out);
std::vector<Transition> FromProto(const google::protobuf::RepeatedPtrField<v1::Transition>& in);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_TRANSITIONS_H_
