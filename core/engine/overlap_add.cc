#include "core/engine/overlap_add.h"

#include <algorithm>

namespace persona::engine {

OverlapAdd::OverlapAdd(const WindowPlan& plan, int dims) : plan_(plan), dims_(dims) {}

OverlapAdd::OverlapAdd(const WindowPlan& plan, int dims, int64_t next_window, int64_t next_frame)
    : plan_(plan), dims_(dims), next_frame_(next_frame), windows_added_(next_window) {}

void OverlapAdd::AddWindow(int64_t k, absl::Span<const float> frames) {
  windows_added_ = k + 1;
  const int64_t start = plan_.WindowStart(k);
  const int64_t begin = std::max(plan_.ContributionBegin(k), next_frame_);
  const int64_t end = plan_.WindowEnd(k);
  while (next_frame_ + static_cast<int64_t>(weights_.size()) < end) {
    sums_.emplace_back(dims_, 0.0);
    weights_.push_back(0.0);
  }
  for (int64_t t = begin; t < end; ++t) {
    const double h = plan_.Envelope(k, t);
    const float* row = frames.data() + (t - start) * dims_;
    std::vector<double>& sum = sums_[t - next_frame_];
    for (int d = 0; d < dims_; ++d) sum[d] += h * row[d];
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
    sums_.pop_front();
    weights_.pop_front();
    ++next_frame_;
    ++popped;
  }
  return popped;
}

}  // namespace persona::engine
