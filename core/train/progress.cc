#include "core/train/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

namespace persona::train {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kBarWidth = 24;
constexpr double kLossSmoothing = 0.9;  // Exponential moving average of the shown loss.

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const int64_t s = static_cast<int64_t>(std::llround(seconds));
  if (s >= 3600) return absl::StrFormat("%dh%02dm", s / 3600, (s % 3600) / 60);
  if (s >= 60) return absl::StrFormat("%dm%02ds", s / 60, s % 60);
  return absl::StrFormat("%ds", s);
}

ProgressBar::ProgressBar(std::string label, int64_t total_steps, int64_t first_step, bool enabled,
                         std::FILE* out)
    : label_(std::move(label)),
      total_(std::max<int64_t>(total_steps, 1)),
      first_(first_step),
      done_(first_step),
      enabled_(enabled),
      terminal_(isatty(fileno(out)) != 0),
      out_(out),
      start_(Clock::now()),
      last_draw_(Clock::now() - std::chrono::seconds(1)) {}

ProgressBar::~ProgressBar() {
  if (!finished_) Finish();
}

void ProgressBar::Update(int64_t done, double loss) {
  done_ = done;
  if (std::isfinite(loss)) {
    smoothed_loss_ = have_loss_ ? kLossSmoothing * smoothed_loss_ + (1 - kLossSmoothing) * loss : loss;
    have_loss_ = true;
  }
  if (!enabled_) return;
  const auto now = Clock::now();
  const int64_t percent = 100 * done_ / total_;
  if (terminal_) {
    if (Seconds(now - last_draw_) < 0.25 && done_ < total_) return;
  } else if (percent / 5 == last_printed_percent_ / 5 && Seconds(now - last_draw_) < 30 && done_ < total_) {
    return;
  }
  last_printed_percent_ = percent;
  last_draw_ = now;
  Draw(false);
}

void ProgressBar::Finish() {
  finished_ = true;
  if (!enabled_) return;
  Draw(true);
}

void ProgressBar::Draw(bool final_line) {
  const double elapsed = Seconds(Clock::now() - start_);
  const int64_t run_steps = done_ - first_;
  const double rate = elapsed > 0 ? run_steps / elapsed : 0;
  const int filled = static_cast<int>(kBarWidth * done_ / total_);
  std::string bar(filled, '#');
  bar.append(kBarWidth - filled, '.');
  std::string line = absl::StrFormat("[%s] %d/%d [%s] %3d%%", label_, done_, total_, bar, 100 * done_ / total_);
  if (have_loss_) absl::StrAppendFormat(&line, " loss %.4f", smoothed_loss_);
  absl::StrAppendFormat(&line, " %.2f it/s", rate);
  if (final_line) {
    absl::StrAppend(&line, " done in ", FormatDuration(elapsed));
  } else {
    absl::StrAppend(&line, " ETA ", rate > 0 ? FormatDuration((total_ - done_) / rate) : "?");
  }
  if (terminal_) {
    std::fprintf(out_, "\r%-100s%s", line.c_str(), final_line ? "\n" : "");
  } else {
    std::fprintf(out_, "%s\n", line.c_str());
  }
  std::fflush(out_);
}

absl::StatusOr<CsvLog> CsvLog::Open(const std::string& path, const std::vector<std::string>& columns,
                                    int64_t keep_through_global_step) {
  std::vector<std::string> kept;
  if (keep_through_global_step >= 0 && std::filesystem::exists(path)) {
    PERSONA_ASSIGN_OR_RETURN(CsvTable table, ReadCsv(path));
    if (table.columns != columns) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": has other columns than this trainer writes"));
    }
    for (const auto& row : table.rows) {
      int64_t global = 0;
      auto it = row.find("global_step");
      if (it == row.end() || !absl::SimpleAtoi(it->second, &global)) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": a row without global_step"));
      }
      if (global > keep_through_global_step) continue;
      std::vector<std::string> cells;
      for (const std::string& column : columns) cells.push_back(row.at(column));
      kept.push_back(absl::StrJoin(cells, ","));
    }
  }
  CsvLog log;
  log.columns_ = columns;
  log.file_ = std::fopen(path.c_str(), "w");
  if (log.file_ == nullptr) return absl::PermissionDeniedError(absl::StrCat("cannot write ", path));
  std::fprintf(log.file_, "%s\n", absl::StrJoin(columns, ",").c_str());
  for (const std::string& line : kept) std::fprintf(log.file_, "%s\n", line.c_str());
  std::fflush(log.file_);
  return log;
}

CsvLog::CsvLog(CsvLog&& other) noexcept
    : file_(std::exchange(other.file_, nullptr)), columns_(std::move(other.columns_)) {}

CsvLog& CsvLog::operator=(CsvLog&& other) noexcept {
  if (this != &other) {
    if (file_ != nullptr) std::fclose(file_);
    file_ = std::exchange(other.file_, nullptr);
    columns_ = std::move(other.columns_);
  }
  return *this;
}

CsvLog::~CsvLog() {
  if (file_ != nullptr) std::fclose(file_);
}

absl::Status CsvLog::Append(const std::map<std::string, std::string>& row) {
  std::vector<std::string> cells;
  for (const std::string& column : columns_) {
    auto it = row.find(column);
    cells.push_back(it == row.end() ? "" : it->second);
  }
  if (std::fprintf(file_, "%s\n", absl::StrJoin(cells, ",").c_str()) < 0 || std::fflush(file_) != 0) {
    return absl::InternalError("cannot append to the training log");
  }
  return absl::OkStatus();
}

absl::StatusOr<CsvTable> ReadCsv(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  CsvTable table;
  bool header = true;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.empty()) continue;
    std::vector<std::string> cells = absl::StrSplit(line, ',');
    if (header) {
      table.columns = cells;
      header = false;
      continue;
    }
    if (cells.size() != table.columns.size()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ":", line_number, ": ", cells.size(),
                                                     " cells, the header has ", table.columns.size()));
    }
    std::map<std::string, std::string> row;
    for (size_t i = 0; i < cells.size(); ++i) row[table.columns[i]] = cells[i];
    table.rows.push_back(std::move(row));
  }
  if (header) return absl::InvalidArgumentError(absl::StrCat(path, ": empty CSV"));
  return table;
}

}  // namespace persona::train
