// Counters of the service for /metrics (Prometheus' text exposition format 0.0.4):
// requests by route and HTTP status, queries by answer status, the query latency
// histogram, reloads. Lock-free (relaxed atomics); one Metrics per server, no globals.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <string>

namespace fastcal::service {

enum class Route { kQuery, kQueryBatch, kInfo, kHealthz, kReadyz, kReload, kMetrics, kOther };
constexpr int kNumRoutes = 8;
const char* RouteName(Route r);

// The answer status of one query (what the JSON "status" field says).
enum class AnswerStatus {
  kOk,
  kOutsideCap,
  kOutsideLayout,
  kTemperatureOutOfRange,
  kInvalidInput,
  kFailedEntries,
  kStrokeOutOfRange,
  kSpeedLimit
};
constexpr int kNumAnswerStatuses = 8;
const char* AnswerStatusName(AnswerStatus s);  // "ok", "outside_cap", ... (docs/service.md)

class Metrics {
 public:
  // One HTTP request answered with `http_status` after `seconds` in the handler.
  void CountRequest(Route route, int http_status, double seconds);
  void CountAnswer(AnswerStatus s) { answers_[static_cast<int>(s)].fetch_add(1, std::memory_order_relaxed); }
  void CountReload(bool ok) { (ok ? reloads_ok_ : reloads_failed_).fetch_add(1, std::memory_order_relaxed); }
  std::uint64_t answers(AnswerStatus s) const { return answers_[static_cast<int>(s)].load(); }
  // The exposition text; `extra` (gauges of the caller, already formatted) is appended.
  std::string PrometheusText(const std::string& extra) const;

  // Upper bounds of the latency histogram's buckets [s] (then +Inf).
  static constexpr std::array<double, 12> kBuckets = {25e-6, 50e-6, 100e-6, 200e-6, 500e-6, 1e-3, 2e-3, 5e-3, 10e-3, 50e-3, 0.1, 1.0};

 private:
  // HTTP status codes counted separately; anything else goes to the last slot.
  static constexpr std::array<int, 19> kCodes = {200, 400, 401, 403, 404, 405, 406, 408, 409, 411,
                                                 413, 414, 415, 422, 429, 431, 500, 503, 0};
  static int CodeIndex(int http_status);
  std::array<std::array<std::atomic<std::uint64_t>, kCodes.size()>, kNumRoutes> requests_{};
  std::array<std::atomic<std::uint64_t>, kNumAnswerStatuses> answers_{};
  // Latency of the query routes (kQuery, kQueryBatch): buckets, count, sum [ns].
  std::array<std::array<std::atomic<std::uint64_t>, kBuckets.size() + 1>, 2> latency_buckets_{};
  std::array<std::atomic<std::uint64_t>, 2> latency_count_{}, latency_sum_ns_{};
  std::atomic<std::uint64_t> reloads_ok_{0}, reloads_failed_{0};
};

}  // namespace fastcal::service
