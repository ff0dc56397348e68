#include "server/ops/metrics_server.h"

#include <deque>
#include <functional>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "httplib.h"

namespace dynamem::ops {
namespace {

// How long a connection may take to send its request, and stay idle between requests.
constexpr time_t kReadTimeoutSeconds = 1;
constexpr time_t kKeepAliveSeconds = 2;
constexpr int kWorkers = 4;
constexpr size_t kMaxPending = 256;

// cpp-httplib's workers take connections oldest first, so a few hundred clients that open a
// connection and never finish their request hold every worker for a read timeout each, and a
// scrape behind them waits for all of them. Here connections are served newest first: a scrape
// waits for at most one read timeout. Past kMaxPending waiting connections the acceptor serves
// the oldest itself, so that a flood slows accepting (then the kernel's backlog refuses) rather
// than holding a file descriptor for each connection.
class NewestFirstPool final : public httplib::TaskQueue {
 public:
  NewestFirstPool() {
    for (int i = 0; i < kWorkers; ++i) workers_.emplace_back([this] { Work(); });
  }

  void enqueue(std::function<void()> fn) override {
    std::function<void()> oldest;
    {
      absl::MutexLock lock(&mu_);
      pending_.push_back(std::move(fn));
      if (pending_.size() > kMaxPending) {
        oldest = std::move(pending_.front());
        pending_.pop_front();
      }
    }
    if (oldest) oldest();
  }

  void shutdown() override {
    {
      absl::MutexLock lock(&mu_);
      stopping_ = true;
    }
    for (std::thread& worker : workers_) worker.join();
  }

 private:
  void Work() {
    for (;;) {
      std::function<void()> fn;
      {
        absl::MutexLock lock(&mu_);
        mu_.Await(absl::Condition(this, &NewestFirstPool::Ready));
        if (pending_.empty()) return;  // stopping, and every connection served
        fn = std::move(pending_.back());
        pending_.pop_back();
      }
      fn();  // serves the connection and closes its socket
    }
  }

  bool Ready() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stopping_ || !pending_.empty(); }

  mutable absl::Mutex mu_;
  std::deque<std::function<void()>> pending_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> workers_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<MetricsServer>> MetricsServer::Start(
    absl::string_view address, absl::string_view flag, const MetricsRegistry* registry) {
  const size_t colon = address.rfind(':');
  int port = -1;
  if (colon == absl::string_view::npos || colon == 0 ||
      !absl::SimpleAtoi(address.substr(colon + 1), &port) || port < 0 || port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat(flag, " must be HOST:PORT, got '", address, "'"));
  }
  std::string host(address.substr(0, colon));
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  std::unique_ptr<MetricsServer> server(new MetricsServer());
  server->http_ = std::make_unique<httplib::Server>();
  server->http_->new_task_queue = [] { return new NewestFirstPool(); };
  server->http_->set_read_timeout(kReadTimeoutSeconds, 0);
  server->http_->set_keep_alive_timeout(kKeepAliveSeconds);
  server->http_->set_payload_max_length(64 * 1024);
  server->http_->Get("/metrics", [registry](const httplib::Request&, httplib::Response& response) {
    response.set_content(registry->Scrape(), "text/plain; version=0.0.4; charset=utf-8");
  });
  const int bound = port == 0 ? server->http_->bind_to_any_port(host)
                              : (server->http_->bind_to_port(host, port) ? port : -1);
  if (bound < 0) {
    return absl::UnavailableError(absl::StrCat(flag, ": cannot listen on ", address));
  }
  server->address_ = absl::StrCat(address.substr(0, colon), ":", bound);
  server->thread_ = std::thread([http = server->http_.get()] { http->listen_after_bind(); });
  return server;
}

MetricsServer::~MetricsServer() {
  http_->stop();
  if (thread_.joinable()) thread_.join();
}

}  // namespace dynamem::ops
