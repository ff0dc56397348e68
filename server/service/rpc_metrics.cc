#include "server/service/rpc_metrics.h"

#include <algorithm>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/time/clock.h"
#include "proto/convert/status_details.h"
#include "server/ops/log.h"

namespace dynamem::server {
namespace {

using grpc::experimental::InterceptionHookPoints;

// The short method name of "/dynamem.v1.Dynamem/Control": "dynamem.v1.Dynamem/Control".
std::string MethodLabel(absl::string_view method) {
  if (!method.empty() && method.front() == '/') method.remove_prefix(1);
  return std::string(method);
}

class Interceptor final : public grpc::experimental::Interceptor {
 public:
  Interceptor(RpcMetrics* metrics, const char* method)
      : metrics_(metrics), method_(MethodLabel(method == nullptr ? "" : method)) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      metrics_->Record(method_, status, absl::Now() - start_);
      if (!status.ok()) metrics_->LogRefused(method_, status);
    }
    methods->Proceed();
  }

 private:
  RpcMetrics* const metrics_;
  const std::string method_;
  const absl::Time start_ = absl::Now();
};

class Factory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit Factory(RpcMetrics* metrics) : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new Interceptor(metrics_, info->method());
  }

 private:
  RpcMetrics* const metrics_;
};

}  // namespace

void RpcMetrics::Record(const std::string& method, const grpc::Status& status,
                        absl::Duration duration) {
  absl::MutexLock lock(&mu_);
  ++calls_[{method, static_cast<int>(status.error_code())}];
  std::unique_ptr<ops::Histogram>& histogram = durations_[method];
  if (histogram == nullptr) histogram = std::make_unique<ops::Histogram>(ops::LatencyBuckets());
  histogram->Observe(absl::ToDoubleSeconds(duration));
}

void RpcMetrics::Collect(ops::Exposition& out) const {
  absl::MutexLock lock(&mu_);
  std::vector<std::pair<std::pair<std::string, int>, uint64_t>> calls(calls_.begin(), calls_.end());
  std::sort(calls.begin(), calls.end());
  out.Family("dynamem_rpc_total", "counter", "gRPC calls served, by method and status code.");
  for (const auto& [key, count] : calls) {
    out.Sample("dynamem_rpc_total",
               {{"method", key.first},
                {"code", absl::StatusCodeToString(static_cast<absl::StatusCode>(key.second))}},
               static_cast<double>(count));
  }
  std::vector<std::string> methods;
  for (const auto& [method, histogram] : durations_) methods.push_back(method);
  std::sort(methods.begin(), methods.end());
  out.Family("dynamem_rpc_duration_seconds", "histogram",
             "How long gRPC calls took from their start to their status (a stream: its life).");
  for (const std::string& method : methods) {
    out.Histogram("dynamem_rpc_duration_seconds", {{"method", method}},
                  durations_.at(method)->Read());
  }
}

void RpcMetrics::LogRefused(const std::string& method, const grpc::Status& status) {
  int64_t dropped = 0;
  if (!refusal_log_.Allow(absl::StrCat(method, " ", status.error_code()), &dropped)) return;
  const absl::Status decoded = DecodeDetails(static_cast<absl::StatusCode>(status.error_code()),
                                             status.error_message(), status.error_details());
  std::vector<ops::LogField> fields = {{"method", method},
                                       {"code", absl::StatusCodeToString(decoded.code())},
                                       {"reason", ReasonOf(decoded)}};
  if (std::optional<std::string> field = FieldOf(decoded)) fields.emplace_back("field", *field);
  fields.emplace_back("message", std::string(decoded.message()));
  if (dropped > 0) fields.emplace_back("dropped", absl::StrCat(dropped));
  ops::Log(ops::LogLevel::kWarning, "request_refused", fields);
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
RpcMetrics::InterceptorFactory() {
  return std::make_unique<Factory>(this);
}

}  // namespace dynamem::server
