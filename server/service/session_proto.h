// The API's messages of a Session and its calls to and from server/session/'s types: copies
// only, the session checks the values (and names the request's fields). Pure functions.
#ifndef DYNAMEM_SERVER_SERVICE_SESSION_PROTO_H_
#define DYNAMEM_SERVER_SERVICE_SESSION_PROTO_H_

#include <vector>

#include "dynamem/v1/dynamem.pb.h"
#include "server/session/session.h"
#include "server/session/session_calls.h"
#include "server/store/store.h"

namespace dynamem::server {

ControlStep FromProto(const v1::ControlRequest& request);
void ToProto(const ControlAnswer& answer, v1::ControlResponse* out);
std::vector<Transition> FromProto(const v1::IngestRequest& request);
std::vector<PredictQuery> FromProto(const v1::PredictRequest& request);
void ToProto(const ActAnswer& answer, v1::ActResponse* out);
void ToProto(const SessionStats& stats, v1::Stats* out);
// The API's view of a session: id, name, options, creation time.
v1::Session ToProto(const Session& session);

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_SESSION_PROTO_H_
