#include "core/train/plots.h"

#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/motion/smplx_layout.h"
#include "core/train/progress.h"
#include "core/util/status_macros.h"

namespace persona::train {
namespace {

constexpr double kPanelWidth = 560, kPanelHeight = 420;
constexpr double kMarginLeft = 72, kMarginRight = 16, kMarginTop = 40, kMarginBottom = 92;

struct Color {
  double r, g, b;
};
// Colour-blind friendly (Okabe-Ito).
constexpr Color kPalette[] = {{0.00, 0.45, 0.70}, {0.90, 0.60, 0.00}, {0.00, 0.62, 0.45}, {0.80, 0.40, 0.00},
                              {0.34, 0.71, 0.91}, {0.80, 0.47, 0.65}, {0.94, 0.89, 0.26}, {0.3, 0.3, 0.3}};
constexpr int kPaletteSize = sizeof(kPalette) / sizeof(kPalette[0]);

using Surface = std::unique_ptr<cairo_surface_t, decltype(&cairo_surface_destroy)>;
using Context = std::unique_ptr<cairo_t, decltype(&cairo_destroy)>;

// A value axis, linear or log10, mapping data to a pixel span.
struct Axis {
  double low = 0, high = 1;
  bool log = false;
  double Map(double value, double pixel_low, double pixel_high) const {
    const double v = log ? std::log10(value) : value;
    const double a = log ? std::log10(low) : low, b = log ? std::log10(high) : high;
    return pixel_low + (v - a) / (b - a) * (pixel_high - pixel_low);
  }
  std::vector<double> Ticks() const {
    std::vector<double> ticks;
    if (log) {
      for (int e = static_cast<int>(std::floor(std::log10(low))); e <= static_cast<int>(std::ceil(std::log10(high)));
           ++e) {
        for (double m : {1.0, 2.0, 5.0}) {
          const double t = m * std::pow(10.0, e);
          if (t >= low * 0.999 && t <= high * 1.001) ticks.push_back(t);
        }
      }
      return ticks;
    }
    const double raw = (high - low) / 6;
    const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
    double step = magnitude;
    for (double m : {1.0, 2.0, 5.0, 10.0}) {
      if (m * magnitude >= raw) {
        step = m * magnitude;
        break;
      }
    }
    for (double t = std::ceil(low / step) * step; t <= high + 1e-9 * step; t += step) ticks.push_back(t);
    return ticks;
  }
};

Axis FitAxis(double low, double high, bool log) {
  Axis axis;
  axis.log = log;
  if (log) {
    axis.low = std::pow(10.0, std::floor(std::log10(low)));
    axis.high = std::pow(10.0, std::ceil(std::log10(high)));
    if (axis.high <= axis.low) axis.high = axis.low * 10;
  } else {
    const double pad = (high - low) * 0.05 + (high == low ? 1.0 : 0.0);
    axis.low = low - pad;
    axis.high = high + pad;
  }
  return axis;
}

std::string TickLabel(double value) {
  if (value == 0) return "0";
  const double a = std::abs(value);
  if (a >= 1e4 || a < 1e-2) return absl::StrFormat("%.0e", value);
  return absl::StrFormat("%g", value);
}

void Text(cairo_t* cr, double x, double y, const std::string& text, double size, double align_x,
          double rotate = 0, bool bold = false) {
  cairo_save(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
  cairo_text_extents_t extents;
  cairo_text_extents(cr, text.c_str(), &extents);
  cairo_translate(cr, x, y);
  cairo_rotate(cr, rotate);
  cairo_move_to(cr, -align_x * extents.width, extents.height / 2);
  cairo_show_text(cr, text.c_str());
  cairo_restore(cr);
}

// Frame, grid, ticks and labels of one plot area; returns the inner box.
struct Box {
  double left, top, right, bottom;
};
Box DrawFrame(cairo_t* cr, double x0, double y0, double width, const std::string& title, const std::string& x_label,
              const std::string& y_label, const Axis& y_axis) {
  Box box{x0 + kMarginLeft, y0 + kMarginTop, x0 + width - kMarginRight, y0 + kPanelHeight - kMarginBottom};
  cairo_set_source_rgb(cr, 0, 0, 0);
  Text(cr, (box.left + box.right) / 2, y0 + 18, title, 13, 0.5, 0, true);
  Text(cr, (box.left + box.right) / 2, box.bottom + 34, x_label, 11, 0.5);
  Text(cr, x0 + 14, (box.top + box.bottom) / 2, y_label, 11, 0.5, -M_PI / 2);
  cairo_set_line_width(cr, 1);
  for (double tick : y_axis.Ticks()) {
    const double y = y_axis.Map(tick, box.bottom, box.top);
    cairo_set_source_rgb(cr, 0.88, 0.88, 0.88);
    cairo_move_to(cr, box.left, y);
    cairo_line_to(cr, box.right, y);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, box.left - 6, y, TickLabel(tick), 10, 1.0);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, box.left, box.top, box.right - box.left, box.bottom - box.top);
  cairo_stroke(cr);
  return box;
}

double TextWidth(cairo_t* cr, const std::string& text, double size) {
  cairo_save(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
  cairo_text_extents_t extents;
  cairo_text_extents(cr, text.c_str(), &extents);
  cairo_restore(cr);
  return extents.x_advance;
}

// Colour keys under the plot, wrapped so no label runs past the right edge.
void Legend(cairo_t* cr, const Box& box, const std::vector<std::string>& labels) {
  double x = box.left, y = box.bottom + 56;
  for (size_t i = 0; i < labels.size(); ++i) {
    const double width = 18 + TextWidth(cr, labels[i], 10);
    if (x > box.left && x + width > box.right) {
      x = box.left;
      y += 16;
    }
    const Color& c = kPalette[i % kPaletteSize];
    cairo_set_source_rgb(cr, c.r, c.g, c.b);
    cairo_rectangle(cr, x, y - 5, 14, 10);
    cairo_fill(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, x + 18, y, labels[i], 10, 0.0);
    x += width + 14;
  }
}

bool Usable(double value, bool log) { return std::isfinite(value) && (!log || value > 0); }

absl::Status WritePng(cairo_surface_t* surface, const std::string& path) {
  if (cairo_surface_write_to_png(surface, path.c_str()) != CAIRO_STATUS_SUCCESS) {
    return absl::PermissionDeniedError(absl::StrCat("cannot write ", path));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status PlotSkeletonSheet(const std::string& png_path, const std::string& title,
                               const std::vector<SkeletonRow>& rows, const std::vector<int>& frames) {
  if (rows.empty() || frames.empty()) return absl::InvalidArgumentError("a skeleton sheet needs rows and frames");
  constexpr int kJoints = motion::kNumJoints;
  constexpr double kCell = 120, kLabel = 150, kTitle = 30, kMargin = 0.15;
  // One scale for every figure: the extent of all drawn poses.
  double low_x = 1e9, high_x = -1e9, low_y = 1e9, high_y = -1e9;
  for (const SkeletonRow& row : rows) {
    for (int frame : frames) {
      if (frame < 0 || static_cast<size_t>(frame + 1) * kJoints * 3 > row.positions.size()) {
        return absl::InvalidArgumentError(absl::StrCat("skeleton sheet: row '", row.label, "' has no frame ", frame));
      }
      for (int j = 0; j < kJoints; ++j) {
        const float* p = row.positions.data() + (static_cast<size_t>(frame) * kJoints + j) * 3;
        low_x = std::min<double>(low_x, p[0]), high_x = std::max<double>(high_x, p[0]);
        low_y = std::min<double>(low_y, p[1]), high_y = std::max<double>(high_y, p[1]);
      }
    }
  }
  const double span = std::max({high_x - low_x, high_y - low_y, 1e-3}) * (1 + 2 * kMargin);
  const double scale = kCell / span, mid_x = (low_x + high_x) / 2, mid_y = (low_y + high_y) / 2;
  const double width = kLabel + kCell * frames.size(), height = kTitle + kCell * rows.size() + 20;
  Surface surface(cairo_image_surface_create(CAIRO_FORMAT_RGB24, static_cast<int>(width), static_cast<int>(height)),
                  cairo_surface_destroy);
  Context cr(cairo_create(surface.get()), cairo_destroy);
  cairo_set_source_rgb(cr.get(), 1, 1, 1);
  cairo_paint(cr.get());
  cairo_set_source_rgb(cr.get(), 0, 0, 0);
  Text(cr.get(), width / 2, kTitle / 2, title, 14, 0.5);
  for (size_t c = 0; c < frames.size(); ++c) {
    Text(cr.get(), kLabel + kCell * (c + 0.5), height - 10, absl::StrFormat("%.1f s", frames[c] / 30.0), 10, 0.5);
  }
  cairo_set_line_cap(cr.get(), CAIRO_LINE_CAP_ROUND);
  for (size_t r = 0; r < rows.size(); ++r) {
    const Color color = kPalette[r % kPaletteSize];
    const double top = kTitle + kCell * r;
    cairo_set_source_rgb(cr.get(), 0, 0, 0);
    Text(cr.get(), 8, top + kCell / 2, rows[r].label, 11, 0.0);
    for (size_t c = 0; c < frames.size(); ++c) {
      const double cx = kLabel + kCell * (c + 0.5), cy = top + kCell / 2;
      const float* pose = rows[r].positions.data() + static_cast<size_t>(frames[c]) * kJoints * 3;
      cairo_set_source_rgb(cr.get(), color.r, color.g, color.b);
      for (int j = 1; j < kJoints; ++j) {
        const int parent = motion::JointParent(j);
        if (parent < 0) continue;
        // Fingers thin, the body thick.
        cairo_set_line_width(cr.get(), j >= 25 ? 0.8 : 2.2);
        // SMPL-X's +x is the body's left: seen from the front it is drawn on the right.
        cairo_move_to(cr.get(), cx + (pose[parent * 3] - mid_x) * scale, cy - (pose[parent * 3 + 1] - mid_y) * scale);
        cairo_line_to(cr.get(), cx + (pose[j * 3] - mid_x) * scale, cy - (pose[j * 3 + 1] - mid_y) * scale);
        cairo_stroke(cr.get());
      }
    }
  }
  return WritePng(surface.get(), png_path);
}

absl::Status PlotLinePanels(const std::string& png_path, const std::vector<LinePanel>& panels) {
  if (panels.empty()) return absl::InvalidArgumentError("no panel to plot");
  Surface surface(cairo_image_surface_create(CAIRO_FORMAT_RGB24, static_cast<int>(kPanelWidth * panels.size()),
                                             static_cast<int>(kPanelHeight)),
                  cairo_surface_destroy);
  Context cr(cairo_create(surface.get()), cairo_destroy);
  cairo_set_source_rgb(cr.get(), 1, 1, 1);
  cairo_paint(cr.get());
  bool any = false;
  for (size_t p = 0; p < panels.size(); ++p) {
    const LinePanel& panel = panels[p];
    double x_low = std::numeric_limits<double>::infinity(), x_high = -x_low, y_low = x_low, y_high = -x_low;
    for (const LineSeries& s : panel.series) {
      for (size_t i = 0; i < s.x.size(); ++i) {
        if (!Usable(s.y[i], panel.log_y) || !std::isfinite(s.x[i])) continue;
        x_low = std::min(x_low, s.x[i]);
        x_high = std::max(x_high, s.x[i]);
        y_low = std::min(y_low, s.y[i]);
        y_high = std::max(y_high, s.y[i]);
      }
    }
    const double x0 = kPanelWidth * p;
    if (!std::isfinite(x_low)) {
      Text(cr.get(), x0 + kPanelWidth / 2, kPanelHeight / 2, panel.title + ": no data", 12, 0.5);
      continue;
    }
    any = true;
    const Axis y_axis = FitAxis(y_low, y_high, panel.log_y);
    const Axis x_axis{x_low, x_high > x_low ? x_high : x_low + 1, false};
    const Box box = DrawFrame(cr.get(), x0, 0, kPanelWidth, panel.title, panel.x_label, panel.y_label, y_axis);
    for (double tick : x_axis.Ticks()) {
      Text(cr.get(), x_axis.Map(tick, box.left, box.right), box.bottom + 12, TickLabel(tick), 10, 0.5);
    }
    std::vector<std::string> labels;
    for (size_t s = 0; s < panel.series.size(); ++s) {
      const LineSeries& series = panel.series[s];
      labels.push_back(series.label);
      const Color& c = kPalette[s % kPaletteSize];
      cairo_set_source_rgb(cr.get(), c.r, c.g, c.b);
      cairo_set_line_width(cr.get(), 1.5);
      bool drawing = false;
      for (size_t i = 0; i < series.x.size(); ++i) {
        if (!Usable(series.y[i], panel.log_y)) {
          drawing = false;
          continue;
        }
        const double x = x_axis.Map(series.x[i], box.left, box.right);
        const double y = y_axis.Map(series.y[i], box.bottom, box.top);
        if (drawing) {
          cairo_line_to(cr.get(), x, y);
        } else {
          cairo_move_to(cr.get(), x, y);
          drawing = true;
        }
      }
      cairo_stroke(cr.get());
    }
    Legend(cr.get(), box, labels);
  }
  if (!any) return absl::InvalidArgumentError("no plottable point in any panel");
  return WritePng(surface.get(), png_path);
}

absl::Status PlotGroupedBars(const std::string& png_path, const std::string& title, const std::string& y_label,
                             const std::vector<std::string>& categories, const std::vector<std::string>& series,
                             const std::vector<std::vector<double>>& values,
                             const std::vector<std::vector<double>>& errors, bool log_scale) {
  if (series.empty() || categories.empty()) return absl::InvalidArgumentError("nothing to plot");
  double low = std::numeric_limits<double>::infinity(), high = -low;
  for (size_t s = 0; s < series.size(); ++s) {
    for (size_t c = 0; c < categories.size(); ++c) {
      const double v = values[s][c], e = errors[s][c];
      if (!Usable(v, log_scale)) continue;
      low = std::min(low, log_scale ? v : std::min(0.0, v - e));
      high = std::max(high, v + e);
    }
  }
  if (!std::isfinite(low)) return absl::InvalidArgumentError("no plottable bar");
  const double width = std::max(kPanelWidth, (40.0 + 36.0 * series.size()) * categories.size() + kMarginLeft + kMarginRight);
  Surface surface(cairo_image_surface_create(CAIRO_FORMAT_RGB24, static_cast<int>(width), static_cast<int>(kPanelHeight)),
                  cairo_surface_destroy);
  Context cr(cairo_create(surface.get()), cairo_destroy);
  cairo_set_source_rgb(cr.get(), 1, 1, 1);
  cairo_paint(cr.get());
  const Axis axis = FitAxis(low, high, log_scale);
  const Box box = DrawFrame(cr.get(), 0, 0, width, title, "", y_label, axis);
  const double group = (box.right - box.left) / categories.size();
  const double bar = group * 0.8 / series.size();
  for (size_t c = 0; c < categories.size(); ++c) {
    cairo_set_source_rgb(cr.get(), 0, 0, 0);
    Text(cr.get(), box.left + group * (c + 0.5), box.bottom + 12, categories[c], 11, 0.5);
    for (size_t s = 0; s < series.size(); ++s) {
      const double v = values[s][c];
      if (!Usable(v, log_scale)) continue;
      const double x = box.left + group * c + group * 0.1 + bar * s;
      const double base = log_scale ? box.bottom : axis.Map(0, box.bottom, box.top);
      const double top = axis.Map(v, box.bottom, box.top);
      const Color& color = kPalette[s % kPaletteSize];
      cairo_set_source_rgb(cr.get(), color.r, color.g, color.b);
      cairo_rectangle(cr.get(), x, top, bar * 0.9, base - top);
      cairo_fill(cr.get());
      const double e = errors[s][c];
      if (e > 0) {
        const double e_low = log_scale ? std::max(v - e, axis.low) : v - e;
        cairo_set_source_rgb(cr.get(), 0, 0, 0);
        cairo_set_line_width(cr.get(), 1);
        const double cx = x + bar * 0.45;
        cairo_move_to(cr.get(), cx, axis.Map(e_low, box.bottom, box.top));
        cairo_line_to(cr.get(), cx, axis.Map(v + e, box.bottom, box.top));
        cairo_stroke(cr.get());
      }
    }
  }
  Legend(cr.get(), box, series);
  return WritePng(surface.get(), png_path);
}

absl::Status PlotTrainingCurves(const std::string& csv_path, const std::string& png_path) {
  PERSONA_ASSIGN_OR_RETURN(CsvTable table, ReadCsv(csv_path));
  auto series_of = [&](int stage, const std::string& column) {
    LineSeries series;
    series.label = column;
    std::vector<double> xs, ys;
    for (const auto& row : table.rows) {
      double s = 0, x = 0, y = 0;
      auto value = row.find(column);
      if (!absl::SimpleAtod(row.at("stage"), &s) || static_cast<int>(s) != stage) continue;
      if (value == row.end() || !absl::SimpleAtod(value->second, &y) || !absl::SimpleAtod(row.at("global_step"), &x)) {
        continue;
      }
      xs.push_back(x);
      ys.push_back(y);
    }
    // Running mean over 1 % of the points.
    const size_t half = std::max<size_t>(0, xs.size() / 200);
    for (size_t i = 0; i < xs.size(); ++i) {
      const size_t a = i >= half ? i - half : 0, b = std::min(xs.size(), i + half + 1);
      double sum = 0;
      for (size_t j = a; j < b; ++j) sum += ys[j];
      series.x.push_back(xs[i]);
      series.y.push_back(sum / static_cast<double>(b - a));
    }
    return series;
  };
  LinePanel stage1{"Stage 1: RVQ-VAE", "global step", "loss", {}, true};
  for (const char* column : {"loss", "rec_geodesic", "rec_l1", "velocity", "commit", "semantic", "contrastive",
                             "phoneme"}) {
    LineSeries s = series_of(1, column);
    if (!s.x.empty()) stage1.series.push_back(std::move(s));
  }
  LinePanel stage2{"Stage 2: CMT and SRT", "global step", "cross-entropy", {}, true};
  for (const char* column : {"cmt_loss", "srt_loss"}) stage2.series.push_back(series_of(2, column));
  LinePanel accuracy{"Stage 2: token accuracy", "global step", "accuracy", {}, false};
  for (const char* column : {"cmt_acc", "srt_acc"}) accuracy.series.push_back(series_of(2, column));
  return PlotLinePanels(png_path, {stage1, stage2, accuracy});
}

}  // namespace persona::train
