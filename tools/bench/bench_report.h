// BenchReport: the figures of one persona-bench run, printed as an aligned
// table and, with --json, as one JSON object on the last line (for scripts
// and docs/performance.md). Not thread-safe.
#ifndef PERSONA_TOOLS_BENCH_BENCH_REPORT_H_
#define PERSONA_TOOLS_BENCH_BENCH_REPORT_H_

#include <nlohmann/json.hpp>

#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace persona::bench {

class BenchReport {
 public:
  explicit BenchReport(std::string kind) { json_["bench"] = std::move(kind); }

  template <typename T>
  void Add(const std::string& key, const T& value) {
    json_[key] = value;
    order_.push_back(key);
  }

  void Print(bool json_last_line) const {
    for (const std::string& key : order_) {
      std::printf("%-40s %s\n", key.c_str(), json_.at(key).dump().c_str());
    }
    if (json_last_line) std::printf("%s\n", json_.dump().c_str());
    std::fflush(stdout);
  }

 private:
  nlohmann::json json_;
  std::vector<std::string> order_;
};

}  // namespace persona::bench

#endif  // PERSONA_TOOLS_BENCH_BENCH_REPORT_H_
