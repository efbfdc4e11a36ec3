// PNG charts for training and evaluation reports, drawn with cairo: line
// panels (training curves from persona-train's CSV log) and grouped bars
// with error bars (per-part errors). Torch-free; every function is
// thread-safe (each draws on its own surface).
#ifndef PERSONA_CORE_TRAIN_PLOTS_H_
#define PERSONA_CORE_TRAIN_PLOTS_H_

#include <string>
#include <vector>

#include "absl/status/status.h"

namespace persona::train {

struct LineSeries {
  std::string label;
  std::vector<double> x;
  std::vector<double> y;
};

struct LinePanel {
  std::string title;
  std::string x_label;
  std::string y_label;
  std::vector<LineSeries> series;
  bool log_y = false;
};

// Panels side by side in one PNG. Non-finite points (and, on a log axis,
// non-positive ones) are skipped. INVALID_ARGUMENT when no panel has a point.
absl::Status PlotLinePanels(const std::string& png_path, const std::vector<LinePanel>& panels);

// Bars of values[series][category] with +-errors[series][category],
// grouped by category.
absl::Status PlotGroupedBars(const std::string& png_path, const std::string& title, const std::string& y_label,
                             const std::vector<std::string>& categories, const std::vector<std::string>& series,
                             const std::vector<std::vector<double>>& values,
                             const std::vector<std::vector<double>>& errors, bool log_scale);

// One row of a skeleton sheet: a system's joint positions (frames x 55 x 3,
// metres, root translation removed).
struct SkeletonRow {
  std::string label;
  std::vector<float> positions;
};

// Stick figures seen from the front (x right, y up), one row per system and
// one column per frame of `frames`, every row drawn at the same scale:
// motion to look at beside the real capture. INVALID_ARGUMENT for no rows
// or frames, or a frame past a row's positions.
absl::Status PlotSkeletonSheet(const std::string& png_path, const std::string& title,
                               const std::vector<SkeletonRow>& rows, const std::vector<int>& frames);

// Three panels from persona-train's train_log.csv: stage-1 losses, stage-2
// losses and stage-2 token accuracies against the global step (running
// means over 1 % of the steps, so the trend reads through batch noise).
absl::Status PlotTrainingCurves(const std::string& csv_path, const std::string& png_path);

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_PLOTS_H_
