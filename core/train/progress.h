// Run reporting for persona-train: a progress bar with loss and ETA on
// stderr, and the CSV training log. Torch-free; neither class is
// thread-safe (the training loop owns them).
#ifndef PERSONA_CORE_TRAIN_PROGRESS_H_
#define PERSONA_CORE_TRAIN_PROGRESS_H_

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace persona::train {

// "[stage 1] 1200/4000 [#####.....] 30% loss 0.1234 4.1 it/s ETA 11m23s".
// On a terminal the line is redrawn in place (at most 4 times a second);
// otherwise a line is printed every 5 % (or at least every 30 s), so logs
// stay readable.
class ProgressBar {
 public:
  // `first_step` > 0 when resuming: the rate counts only this run's steps.
  ProgressBar(std::string label, int64_t total_steps, int64_t first_step, bool enabled, std::FILE* out = stderr);
  ~ProgressBar();

  // `done` steps finished, `loss` the latest loss.
  void Update(int64_t done, double loss);
  // Final line with the total time.
  void Finish();

 private:
  void Draw(bool final_line);

  std::string label_;
  int64_t total_;
  int64_t first_;
  int64_t done_ = 0;
  double smoothed_loss_ = 0;
  bool have_loss_ = false;
  bool enabled_;
  bool terminal_;
  bool finished_ = false;
  std::FILE* out_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  int64_t last_printed_percent_ = -1;
};

// "1h02m", "3m07s", "12s".
std::string FormatDuration(double seconds);

// The CSV log: a header of `columns`, then one row per step; a value a row
// lacks is an empty cell. Appends after the rows a resumed run keeps.
class CsvLog {
 public:
  // Opens `path`. With keep_through_global_step >= 0, an existing log is
  // cut to its rows with global_step <= that value (a resume); otherwise it
  // is replaced. INVALID_ARGUMENT when an existing log has other columns.
  static absl::StatusOr<CsvLog> Open(const std::string& path, const std::vector<std::string>& columns,
                                     int64_t keep_through_global_step);
  CsvLog(CsvLog&& other) noexcept;
  CsvLog& operator=(CsvLog&& other) noexcept;
  ~CsvLog();

  // Writes one row (flushed, so a crash keeps the log).
  absl::Status Append(const std::map<std::string, std::string>& row);

 private:
  CsvLog() = default;
  std::FILE* file_ = nullptr;
  std::vector<std::string> columns_;
};

// Reads a CSV written by CsvLog: the header and the rows as column -> text.
struct CsvTable {
  std::vector<std::string> columns;
  std::vector<std::map<std::string, std::string>> rows;
};
absl::StatusOr<CsvTable> ReadCsv(const std::string& path);

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_PROGRESS_H_
