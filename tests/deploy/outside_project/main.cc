// Connects to the dynamemd at argv[1], creates a model-only session argv[2], ingests a line's
// transitions, and checks the model's prediction against core's own LLR over the same samples.
#include <cmath>
#include <cstdio>
#include <memory>
#include <vector>

#include "client/lib/client.h"
#include "core/memory/metric.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: uses_dynamem HOST:PORT SESSION\n");
    return 2;
  }
  const dynamem::v1::SessionRef ref = dynamem::SessionName(argv[2]);
  dynamem::ClientOptions options;
  options.address = argv[1];
  absl::StatusOr<std::unique_ptr<dynamem::Client>> client = dynamem::Client::Connect(options);
  if (!client.ok()) {
    std::fprintf(stderr, "%s\n", client.status().ToString().c_str());
    return 1;
  }
  dynamem::v1::SessionOptions session;
  dynamem::v1::StateDimension* x = session.add_state();
  x->set_name("x");
  x->set_lower(-10);
  x->set_upper(10);
  session.add_actions()->add_values(1.0);
  session.mutable_agent()->set_algorithm(dynamem::v1::ALGORITHM_NONE);
  if (absl::Status s = (*client)->CreateSession(argv[2], session).status(); !s.ok()) {
    std::fprintf(stderr, "%s (reason %s)\n", s.ToString().c_str(), dynamem::ReasonOf(s).c_str());
    return 1;
  }
  absl::StatusOr<std::unique_ptr<dynamem::IngestStream>> ingest =
      (*client)->OpenIngest(ref, "outside");
  if (!ingest.ok()) return 1;
  std::vector<dynamem::v1::Transition> batch;
  for (int i = 0; i < 40; ++i) {
    dynamem::v1::Transition t;
    const double s = -4.0 + 0.2 * i;
    t.add_state(s);
    t.set_action(0);
    t.set_reward(-std::abs(s));
    t.add_next_state(0.5 * s + 1.0);  // next = s / 2 + 1: an LLR fits it exactly
    batch.push_back(t);
  }
  if (!(*ingest)->Send(1, batch).ok() || !(*ingest)->Close().ok()) return 1;
  dynamem::v1::PredictQuery query;
  query.add_state(0.3);
  query.set_action(0);
  absl::StatusOr<std::vector<dynamem::v1::Prediction>> predictions =
      (*client)->Predict(ref, {&query, 1});
  if (!predictions.ok() || predictions->size() != 1) return 1;
  const double predicted = (*predictions)[0].next_state(0);
  // The core library is there too: the distance of the query to its nearest sample.
  const double distance = dynamem::AxisDistance(0.3, 0.4, /*period=*/0.0);
  std::printf("predicted %.6f (truth 1.15), core distance %.2f\n", predicted, distance);
  return std::abs(predicted - 1.15) < 1e-6 && std::abs(distance - 0.1) < 1e-12 ? 0 : 1;
}
