// The arguments and answers of a session's calls (server/session/session_calls.h) to and from
// their API messages. A ControlRequest's stream fields (session, client_id, take_over) are the
// service's, not a ControlStep's: ToProto leaves them as they are. Copies only: the session
// checks the values and names the request's fields. Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_SESSION_CALLS_H_
#define DYNAMEM_PROTO_CONVERT_SESSION_CALLS_H_

#include <vector>

#include "dynamem/v1/dynamem.pb.h"
#include "server/session/session_calls.h"

namespace dynamem {

server::ControlStep FromProto(const v1::ControlRequest& in);
void ToProto(const server::ControlStep& step, v1::ControlRequest* out);

server::ControlAnswer FromProto(const v1::ControlResponse& in);
void ToProto(const server::ControlAnswer& answer, v1::ControlResponse* out);

server::ActAnswer FromProto(const v1::ActResponse& in);
void ToProto(const server::ActAnswer& answer, v1::ActResponse* out);

server::PredictQuery FromProto(const v1::PredictQuery& in);
void ToProto(const server::PredictQuery& query, v1::PredictQuery* out);
std::vector<server::PredictQuery> FromProto(
    const google::protobuf::RepeatedPtrField<v1::PredictQuery>& in);

server::SessionStats FromProto(const v1::Stats& in);
void ToProto(const server::SessionStats& stats, v1::Stats* out);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_SESSION_CALLS_H_
