#include "core/engine/overlap_add.h"

#include <algorithm>
#include <optional>

namespace persona::engine {
namespace {
constexpr size_t kHistoryFrames = 2;  // Position and velocity at the handover.
}  // namespace

OverlapAdd::OverlapAdd(const WindowPlan& plan, int dims, int handover_dims)
    : plan_(plan), dims_(dims), handover_dims_(handover_dims < 0 ? dims : std::min(handover_dims, dims)) {}

OverlapAdd::OverlapAdd(const WindowPlan& plan, int dims, int handover_dims, int64_t next_window, int64_t next_frame,
                       absl::Span<const float> history)
    : OverlapAdd(plan, dims, handover_dims) {
  next_frame_ = next_frame;
  windows_added_ = next_window;
  for (size_t at = 0; at + dims_ <= history.size(); at += dims_) {
    history_.emplace_back(history.begin() + at, history.begin() + at + dims_);
  }
  while (history_.size() > kHistoryFrames) history_.pop_front();
}

std::vector<float> OverlapAdd::handover_history() const {
  std::vector<float> flat;
  for (const std::vector<double>& frame : history_) flat.insert(flat.end(), frame.begin(), frame.end());
  return flat;
}

void OverlapAdd::AddWindow(int64_t k, absl::Span<const float> frames) {
  windows_added_ = k + 1;
  const int64_t start = plan_.WindowStart(k);
  const int64_t begin = std::max(plan_.ContributionBegin(k), next_frame_);
  const int64_t end = plan_.WindowEnd(k);
  while (next_frame_ + static_cast<int64_t>(weights_.size()) < end) {
    sums_.emplace_back(dims_, 0.0);
    weights_.push_back(0.0);
  }
  if (begin >= end) return;
  // The handover offset: where the final frames before `begin` are, minus
  // where this window puts them (value and velocity), decaying from there.
  // Without the frame before `begin` there is nothing to continue.
  std::vector<double> d0, v0;
  if (plan_.handover_decay_frames > 0 && k > 0 && begin - 2 >= start) {
    auto final_frame = [&](int64_t t) -> std::optional<std::vector<double>> {
      if (t >= next_frame_) {
        const size_t i = static_cast<size_t>(t - next_frame_);
        if (i >= weights_.size() || weights_[i] <= 0) return std::nullopt;
        std::vector<double> value(sums_[i]);
        for (double& v : value) v = static_cast<float>(v / weights_[i]);  // As PopFinal delivers it.
        return value;
      }
      const int64_t back = next_frame_ - t;  // 1 = the last popped frame.
      if (back > static_cast<int64_t>(history_.size())) return std::nullopt;
      return history_[history_.size() - back];
    };
    std::optional<std::vector<double>> last = final_frame(begin - 1), before = final_frame(begin - 2);
    if (last) {
      const float* x1 = frames.data() + (begin - 1 - start) * dims_;
      const float* x2 = frames.data() + (begin - 2 - start) * dims_;
      d0.resize(handover_dims_);
      v0.assign(handover_dims_, 0.0);
      for (int d = 0; d < handover_dims_; ++d) {
        d0[d] = (*last)[d] - x1[d];
        if (before) v0[d] = ((*last)[d] - (*before)[d]) - (x1[d] - x2[d]);
      }
    }
  }
  for (int64_t t = begin; t < end; ++t) {
    const double h = plan_.Envelope(k, t);
    const float* row = frames.data() + (t - start) * dims_;
    std::vector<double>& sum = sums_[t - next_frame_];
    if (d0.empty()) {
      for (int d = 0; d < dims_; ++d) sum[d] += h * row[d];
    } else {
      const int64_t n = t - (begin - 1);
      for (int d = 0; d < handover_dims_; ++d) {
        sum[d] += h * (row[d] + HandoverOffset(d0[d], v0[d], plan_.handover_decay_frames, n));
      }
      for (int d = handover_dims_; d < dims_; ++d) sum[d] += h * row[d];
    }
    weights_[t - next_frame_] += h;
  }
}

int64_t OverlapAdd::PopFinal(int64_t limit, bool end_of_stream, std::vector<float>* out) {
  int64_t final_end = end_of_stream ? next_frame_ + static_cast<int64_t>(weights_.size())
                                    : (windows_added_ > 0 ? plan_.FinalAfterWindow(windows_added_ - 1) : 0);
  final_end = std::min(final_end, limit);
  int64_t popped = 0;
  while (next_frame_ < final_end && !weights_.empty()) {
    const double weight = weights_.front();
    for (int d = 0; d < dims_; ++d) out->push_back(static_cast<float>(sums_.front()[d] / weight));
    if (plan_.handover_decay_frames > 0) {
      // As delivered (float), so a resumed stream, which gets these from its
      // checkpoint, continues from exactly the same values.
      // The oldest frame's buffer is reused: no allocation per frame.
      std::vector<double> frame;
      if (history_.size() == kHistoryFrames) {
        frame = std::move(history_.front());
        history_.pop_front();
      }
      frame.assign(out->end() - dims_, out->end());
      history_.push_back(std::move(frame));
    }
    sums_.pop_front();
    weights_.pop_front();
    ++next_frame_;
    ++popped;
  }
  return popped;
}

}  // namespace persona::engine
