// MetricsServer: serves a MetricsRegistry's scrape over HTTP (cpp-httplib) at GET /metrics, in
// the text exposition format, on its own thread; every other path is 404. Plain HTTP: bind it to
// an address that only the scraper reaches (docs/operations.md).
//
// Borrows the registry (it must outlive the server). Start and the destructor are not
// concurrent with each other; the scrapes run on the server's thread.
#ifndef DYNAMEM_SERVER_OPS_METRICS_SERVER_H_
#define DYNAMEM_SERVER_OPS_METRICS_SERVER_H_

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "server/ops/metrics.h"

namespace httplib {
class Server;
}

namespace dynamem::ops {

class MetricsServer {
 public:
  // Listens on `address` (HOST:PORT; port 0 picks one). INVALID_ARGUMENT naming `flag` for an
  // address of another form, UNAVAILABLE when it cannot listen.
  static absl::StatusOr<std::unique_ptr<MetricsServer>> Start(absl::string_view address,
                                                              absl::string_view flag,
                                                              const MetricsRegistry* registry);
  // Stops listening and joins the thread.
  ~MetricsServer();

  // HOST:PORT it listens on, with the port it was given.
  const std::string& address() const { return address_; }

 private:
  MetricsServer() = default;

  std::unique_ptr<httplib::Server> http_;
  std::thread thread_;
  std::string address_;
};

}  // namespace dynamem::ops

#endif  // DYNAMEM_SERVER_OPS_METRICS_SERVER_H_
