// The flags persona-train and persona-eval share to name their data
// (--data, --motion, --audio, --textgrid, --sem, --train_fraction,
// --speakers), and their reading into a train::DataSource.
//
// Read after absl::ParseCommandLine; not thread-safe with flag mutation.
#ifndef PERSONA_TOOLS_COMMON_DATA_FLAGS_H_
#define PERSONA_TOOLS_COMMON_DATA_FLAGS_H_

#include "absl/status/statusor.h"
#include "core/train/training_set.h"

namespace persona::tools {

// The data flags as a DataSource (train_fraction defaults to 0.8 for one
// clip and 1 for a directory). INVALID_ARGUMENT names a bad --speakers
// entry; the source itself is validated where it is opened.
absl::StatusOr<train::DataSource> DataSourceFromFlags();

}  // namespace persona::tools

#endif  // PERSONA_TOOLS_COMMON_DATA_FLAGS_H_
