#include "core/util/blas_info.h"

#include <gtest/gtest.h>

namespace persona {
namespace {

// The test binary does not link a BLAS itself; detection must still answer
// without crashing and never claim an optimised BLAS it cannot see.
TEST(BlasInfoTest, ReportsAVendor) {
  const BlasInfo info = DetectBlas();
  EXPECT_FALSE(info.vendor.empty());
  if (info.vendor == "reference" || info.vendor == "unknown") {
    EXPECT_FALSE(info.optimized);
  }
}

}  // namespace
}  // namespace persona
