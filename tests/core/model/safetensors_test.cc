#include "core/model/safetensors.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>

#include "tests/testing/status_matchers.h"

namespace persona::model {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

TensorRecord Floats(std::vector<int64_t> shape, std::vector<float> values) {
  TensorRecord r;
  r.dtype = TensorDtype::kF32;
  r.shape = std::move(shape);
  r.data.assign(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
  return r;
}

SafetensorsFile Sample() {
  SafetensorsFile file;
  file.metadata["format"] = "test";
  file.tensors["a.weight"] = Floats({2, 3}, {1, 2, 3, 4, 5, 6});
  file.tensors["b.bias"] = Floats({4}, {-1, 0.5f, 7, 8});
  return file;
}

TEST(SafetensorsTest, RoundTripsTensorsAndMetadata) {
  const std::string bytes = SerializeSafetensors(Sample());
  uint64_t header = 0;
  std::memcpy(&header, bytes.data(), 8);
  EXPECT_EQ((8 + header) % 8, 0u) << "tensor data must be 8-byte aligned";
  PERSONA_ASSERT_OK_AND_ASSIGN(SafetensorsFile back, ParseSafetensors(bytes, "sample"));
  EXPECT_EQ(back.metadata.at("format"), "test");
  ASSERT_EQ(back.tensors.size(), 2u);
  EXPECT_EQ(back.tensors.at("a.weight").shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(back.tensors.at("b.bias").data, Sample().tensors.at("b.bias").data);
}

TEST(SafetensorsTest, TruncatedFileNamesTheTensorThatDoesNotFit) {
  const std::string bytes = SerializeSafetensors(Sample());
  auto parsed = ParseSafetensors(bytes.substr(0, bytes.size() - 4), "model.safetensors");
  EXPECT_THAT(parsed, StatusIs(absl::StatusCode::kInvalidArgument,
                               HasSubstr("tensor 'b.bias': data ends at byte")));
}

TEST(SafetensorsTest, RejectsCorruptHeaders) {
  EXPECT_THAT(ParseSafetensors("abc", "x"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("truncated")));
  std::string bytes = SerializeSafetensors(Sample());
  bytes[0] = '\xff';  // Header length far beyond the file.
  EXPECT_THAT(ParseSafetensors(bytes, "x"), StatusIs(absl::StatusCode::kInvalidArgument));
  std::string garbage(8, '\0');
  garbage[0] = 4;
  garbage += "{{{{";
  EXPECT_THAT(ParseSafetensors(garbage, "x"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not JSON")));
}

TEST(SafetensorsTest, RejectsShapeThatDisagreesWithByteRange) {
  SafetensorsFile file = Sample();
  file.tensors["a.weight"].shape = {3, 3};  // 9 floats claimed, 6 stored.
  auto parsed = ParseSafetensors(SerializeSafetensors(file), "x");
  EXPECT_THAT(parsed, StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("tensor 'a.weight'")));
}

}  // namespace
}  // namespace persona::model
