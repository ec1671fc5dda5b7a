#include "service/metrics.h"

#include <fmt/format.h>

namespace fastcal::service {

const char* RouteName(Route r) {
  switch (r) {
    case Route::kQuery:
      return "query";
    case Route::kQueryBatch:
      return "query_batch";
    case Route::kInfo:
      return "info";
    case Route::kHealthz:
      return "healthz";
    case Route::kReadyz:
      return "readyz";
    case Route::kReload:
      return "reload";
    case Route::kMetrics:
      return "metrics";
    case Route::kOther:
      return "other";
  }
  return "other";
}

const char* AnswerStatusName(AnswerStatus s) {
  switch (s) {
    case AnswerStatus::kOk:
      return "ok";
    case AnswerStatus::kOutsideCap:
      return "outside_cap";
    case AnswerStatus::kOutsideLayout:
      return "outside_layout";
    case AnswerStatus::kTemperatureOutOfRange:
      return "temperature_out_of_range";
    case AnswerStatus::kInvalidInput:
      return "invalid_input";
    case AnswerStatus::kFailedEntries:
      return "failed_entries";
    case AnswerStatus::kStrokeOutOfRange:
      return "stroke_out_of_range";
    case AnswerStatus::kSpeedLimit:
      return "speed_limit";
  }
  return "?";
}

int Metrics::CodeIndex(int http_status) {
  for (size_t i = 0; i + 1 < kCodes.size(); ++i)
    if (kCodes[i] == http_status) return static_cast<int>(i);
  return static_cast<int>(kCodes.size()) - 1;
}

void Metrics::CountRequest(Route route, int http_status, double seconds) {
  const int r = static_cast<int>(route);
  requests_[r][CodeIndex(http_status)].fetch_add(1, std::memory_order_relaxed);
  if (route != Route::kQuery && route != Route::kQueryBatch) return;
  const int h = route == Route::kQuery ? 0 : 1;
  size_t b = 0;
  while (b < kBuckets.size() && seconds > kBuckets[b]) ++b;
  latency_buckets_[h][b].fetch_add(1, std::memory_order_relaxed);
  latency_count_[h].fetch_add(1, std::memory_order_relaxed);
  latency_sum_ns_[h].fetch_add(static_cast<std::uint64_t>(seconds * 1e9), std::memory_order_relaxed);
}

std::string Metrics::PrometheusText(const std::string& extra) const {
  fmt::memory_buffer out;
  auto add = [&](auto&&... a) { fmt::format_to(std::back_inserter(out), a...); };
  add("# HELP fastcal_http_requests_total HTTP requests answered, by route and status code (code \"other\": any other).\n");
  add("# TYPE fastcal_http_requests_total counter\n");
  for (int r = 0; r < kNumRoutes; ++r)
    for (size_t c = 0; c < kCodes.size(); ++c) {
      const std::uint64_t n = requests_[r][c].load(std::memory_order_relaxed);
      if (n == 0) continue;
      const std::string code = kCodes[c] ? std::to_string(kCodes[c]) : "other";
      add("fastcal_http_requests_total{{route=\"{}\",code=\"{}\"}} {}\n", RouteName(static_cast<Route>(r)), code, n);
    }
  add("# HELP fastcal_query_answers_total Query answers (single and batch items) by status; refusals are every status but ok.\n");
  add("# TYPE fastcal_query_answers_total counter\n");
  for (int s = 0; s < kNumAnswerStatuses; ++s)
    add("fastcal_query_answers_total{{status=\"{}\"}} {}\n", AnswerStatusName(static_cast<AnswerStatus>(s)),
        answers_[s].load(std::memory_order_relaxed));
  add("# HELP fastcal_query_duration_seconds Time in the handler of the query routes (from the request's arrival to the answer).\n");
  add("# TYPE fastcal_query_duration_seconds histogram\n");
  for (int h = 0; h < 2; ++h) {
    const char* route = h == 0 ? "query" : "query_batch";
    std::uint64_t cumulative = 0;
    for (size_t b = 0; b <= kBuckets.size(); ++b) {
      cumulative += latency_buckets_[h][b].load(std::memory_order_relaxed);
      const std::string le = b < kBuckets.size() ? fmt::format("{}", kBuckets[b]) : "+Inf";
      add("fastcal_query_duration_seconds_bucket{{route=\"{}\",le=\"{}\"}} {}\n", route, le, cumulative);
    }
    add("fastcal_query_duration_seconds_sum{{route=\"{}\"}} {}\n", route, latency_sum_ns_[h].load(std::memory_order_relaxed) * 1e-9);
    add("fastcal_query_duration_seconds_count{{route=\"{}\"}} {}\n", route, latency_count_[h].load(std::memory_order_relaxed));
  }
  add("# HELP fastcal_reloads_total Database reloads, by result.\n# TYPE fastcal_reloads_total counter\n");
  add("fastcal_reloads_total{{result=\"ok\"}} {}\nfastcal_reloads_total{{result=\"failed\"}} {}\n", reloads_ok_.load(),
      reloads_failed_.load());
  out.append(extra.data(), extra.data() + extra.size());
  return fmt::to_string(out);
}

}  // namespace fastcal::service
