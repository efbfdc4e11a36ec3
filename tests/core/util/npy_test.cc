#include "core/util/npy.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/util/file_io.h"
#include "tests/core/numpy_runner.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

// A .npy file with a hand-written header, for inputs numpy would not write.
std::string NpyWithHeader(const std::string& dict, const std::string& payload, int major = 1) {
  std::string out = "\x93NUMPY";
  out.push_back(static_cast<char>(major));
  out.push_back('\0');
  const std::string header = dict + "\n";
  if (major == 1) {
    out.push_back(static_cast<char>(header.size() & 0xFF));
    out.push_back(static_cast<char>(header.size() >> 8));
  } else {
    const uint32_t length = static_cast<uint32_t>(header.size());
    out.append(reinterpret_cast<const char*>(&length), 4);
  }
  return out + header + payload;
}

TEST(NpyTest, SerializeThenParseRoundTripsFloats) {
  const std::vector<float> values = {1.5f, -2.0f, 3.25f, 0.0f, 1e-30f, -7.0f};
  const NpyArray array = NpyArray::FromFloats({2, 3}, values);
  PERSONA_ASSERT_OK_AND_ASSIGN(NpyArray parsed, ParseNpy(SerializeNpy(array), "a.npy"));
  EXPECT_EQ(parsed.dtype, NpyDtype::kFloat32);
  EXPECT_THAT(parsed.shape, ElementsAre(2, 3));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> back, parsed.ToFloats());
  EXPECT_EQ(back, values);
}

TEST(NpyTest, HeaderIsPaddedTo64BytesLikeNumpy) {
  const std::string bytes = SerializeNpy(NpyArray::FromDoubles({300}, std::vector<double>(300, 1.0)));
  const size_t header_length = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  EXPECT_EQ((10 + header_length) % 64, 0u);
  EXPECT_EQ(bytes[10 + header_length - 1], '\n');
  EXPECT_THAT(bytes.substr(10, header_length), HasSubstr("{'descr': '<f8', 'fortran_order': False, 'shape': (300,), }"));
}

TEST(NpyTest, ConvertsBetweenNumericDtypes) {
  const std::vector<int32_t> ints = {1, -2, 3};
  const NpyArray array = NpyArray::FromInt32({3}, ints);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<double> doubles, array.ToDoubles());
  EXPECT_THAT(doubles, ElementsAre(1.0, -2.0, 3.0));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<int64_t> int64s, array.ToInt64s());
  EXPECT_THAT(int64s, ElementsAre(1, -2, 3));
  const NpyArray f8 = NpyArray::FromDoubles({}, std::vector<double>{0.1});
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> floats, f8.ToFloats());
  EXPECT_THAT(floats, ElementsAre(0.1f));
  EXPECT_THAT(f8.ToInt64s(), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(NpyArray::FromString("x").ToFloats(), StatusIs(absl::StatusCode::kInvalidArgument));
}

TEST(NpyTest, UnicodeScalarsRoundTripUtf8) {
  for (const std::string text : {"smplx2020", "neutral", "", "h\xC3\xA9llo \xE2\x9C\x93 \xF0\x9F\x98\x80"}) {
    const NpyArray array = NpyArray::FromString(text);
    PERSONA_ASSERT_OK_AND_ASSIGN(NpyArray parsed, ParseNpy(SerializeNpy(array), "s.npy"));
    EXPECT_EQ(parsed.DtypeString(), array.DtypeString());
    PERSONA_ASSERT_OK_AND_ASSIGN(std::string back, parsed.ToString());
    EXPECT_EQ(back, text);
  }
  EXPECT_EQ(NpyArray::FromString("smplx2020").DtypeString(), "<U9");
  EXPECT_THAT(NpyArray::FromFloats({1}, std::vector<float>{1}).ToString(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not a unicode string")));
}

TEST(NpyTest, ParsesVersion2HeadersBoolsAndBytes) {
  PERSONA_ASSERT_OK_AND_ASSIGN(
      NpyArray bools, ParseNpy(NpyWithHeader("{'descr': '|b1', 'fortran_order': False, 'shape': (3,), }",
                                             std::string("\x01\x00\x01", 3), 2),
                               "b.npy"));
  EXPECT_EQ(bools.dtype, NpyDtype::kBool);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<int64_t> values, bools.ToInt64s());
  EXPECT_THAT(values, ElementsAre(1, 0, 1));
  PERSONA_ASSERT_OK_AND_ASSIGN(
      NpyArray bytes, ParseNpy(NpyWithHeader("{\"descr\":\"|u1\",\"shape\":(2, 1),\"fortran_order\":False}", "\x07\x09"),
                               "u.npy"));
  EXPECT_THAT(bytes.shape, ElementsAre(2, 1));
}

TEST(NpyTest, RejectsBadInputWithTheNameAndTheProblem) {
  const std::string f4_dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }";
  struct Case {
    std::string bytes;
    std::string problem;
  };
  const std::vector<Case> cases = {
      {"not numpy at all", "bad magic"},
      {NpyWithHeader(f4_dict, std::string(7, '\0')), "truncated"},
      {NpyWithHeader(f4_dict, std::string(9, '\0')), "need 8"},
      {NpyWithHeader("{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }", std::string(8, '\0')),
       "big-endian"},
      {NpyWithHeader("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }", std::string(16, '\0')),
       "Fortran"},
      {NpyWithHeader("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,), }", std::string(4, '\0')),
       "structured"},
      {NpyWithHeader("{'descr': '|O', 'fortran_order': False, 'shape': (1,), }", std::string(8, '\0')),
       "unsupported dtype"},
      {NpyWithHeader("{'descr': '<f4', 'fortran_order': False, 'shape': (4611686018427387904, 8), }", ""),
       "too large"},
      {NpyWithHeader("{'descr': '<f4', 'fortran_order': False, 'shape': (two,), }", ""), "non-integer"},
      {NpyWithHeader("{'descr': '<f4', 'shape': (2,), }", std::string(8, '\0')), "lacks"},
      {std::string("\x93NUMPY\x01\x00\xFF\x00{", 11), "truncated npy header"},
      {std::string("\x93NUMPY\x07\x00\x00\x00", 10), "version 7"},
  };
  for (const Case& c : cases) {
    EXPECT_THAT(ParseNpy(c.bytes, "bad.npy"),
                StatusIs(absl::StatusCode::kInvalidArgument, AllOf(HasSubstr("bad.npy"), HasSubstr(c.problem))))
        << c.problem;
  }
}

NpzContents SampleContents() {
  NpzContents contents;
  contents["poses"] = NpyArray::FromFloats({2, 2}, std::vector<float>{1, 2, 3, 4});
  contents["trans"] = NpyArray::FromDoubles({1, 3}, std::vector<double>{0.5, 1.25, -3});
  contents["gender"] = NpyArray::FromString("neutral");
  const int32_t rate = 30;
  contents["mocap_frame_rate"] = NpyArray::FromInt32({}, absl::MakeConstSpan(&rate, 1));
  return contents;
}

TEST(NpzTest, WriteThenReadRoundTrips) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, WriteNpzBytes(SampleContents()));
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents back, ReadNpzBytes(bytes, "x.npz"));
  ASSERT_EQ(back.size(), 4u);
  for (const auto& [key, array] : SampleContents()) {
    ASSERT_TRUE(back.count(key)) << key;
    EXPECT_EQ(back[key].DtypeString(), array.DtypeString()) << key;
    EXPECT_EQ(back[key].shape, array.shape) << key;
    EXPECT_EQ(back[key].data, array.data) << key;
  }
}

TEST(NpzTest, WritingIsDeterministic) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string first, WriteNpzBytes(SampleContents()));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string second, WriteNpzBytes(SampleContents()));
  EXPECT_EQ(first, second);
}

TEST(NpzTest, EmptyArchiveRoundTrips) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, WriteNpzBytes({}));
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents back, ReadNpzBytes(bytes, "empty.npz"));
  EXPECT_TRUE(back.empty());
}

TEST(NpzTest, RejectsTruncatedAndCorruptZips) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, WriteNpzBytes(SampleContents()));
  for (size_t keep : {size_t{0}, size_t{10}, bytes.size() / 2, bytes.size() - 1}) {
    EXPECT_THAT(ReadNpzBytes(bytes.substr(0, keep), "cut.npz"),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cut.npz")))
        << "kept " << keep << " of " << bytes.size();
  }
  // Damage the poses payload: the zip CRC must catch it.
  std::string damaged = bytes;
  const size_t payload = damaged.find("\x93NUMPY") + 128 + 2;
  damaged[payload] ^= 0x55;
  EXPECT_THAT(ReadNpzBytes(damaged, "crc.npz"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("crc.npz")));
}

TEST(NpzTest, RejectsInconsistentArraysOnWrite) {
  NpzContents contents;
  contents["x"] = NpyArray::FromFloats({3}, std::vector<float>{1, 2});
  EXPECT_THAT(WriteNpzBytes(contents), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'x'")));
}

TEST(NpzTest, ChunkedWritingGivesAnArchiveThatReadsBackWhateverTheChunkSize) {
  NpzContents contents = SampleContents();
  std::vector<float> big(10000);
  for (size_t i = 0; i < big.size(); ++i) big[i] = static_cast<float>(i) * 0.5f;
  contents["big"] = NpyArray::FromFloats({100, 100}, big);
  for (size_t chunk_bytes : {size_t{1}, size_t{7}, size_t{4096}, size_t{1} << 20}) {
    std::string bytes;
    size_t largest = 0;
    PERSONA_ASSERT_OK(WriteNpzChunks(contents, chunk_bytes, [&](absl::string_view chunk) {
      largest = std::max(largest, chunk.size());
      bytes.append(chunk.data(), chunk.size());
      return true;
    }));
    EXPECT_LE(largest, chunk_bytes);
    PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents back, ReadNpzBytes(bytes, "chunked.npz"));
    ASSERT_EQ(back.size(), contents.size()) << chunk_bytes;
    for (const auto& [key, array] : contents) {
      EXPECT_EQ(back[key].DtypeString(), array.DtypeString()) << key;
      EXPECT_EQ(back[key].shape, array.shape) << key;
      EXPECT_EQ(back[key].data, array.data) << key;
    }
  }
}

TEST(NpzTest, ChunkedWritingStopsWhenTheReceiverDoesAndChecksArrays) {
  int calls = 0;
  EXPECT_THAT(WriteNpzChunks(SampleContents(), 16, [&](absl::string_view) { return ++calls < 3; }),
              StatusIs(absl::StatusCode::kCancelled));
  EXPECT_EQ(calls, 3) << "nothing more is offered once the receiver stops";
  NpzContents bad;
  bad["x"] = NpyArray::FromFloats({3}, std::vector<float>{1, 2});
  EXPECT_THAT(WriteNpzChunks(bad, 16, [](absl::string_view) { return true; }),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'x'")));
}

TEST(NpzTest, MissingFileIsNotFound) {
  EXPECT_THAT(ReadNpzFile("/nonexistent/dir/x.npz"),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("/nonexistent/dir/x.npz")));
}

TEST(NpzTest, FilesWeWriteLoadInNumpy) {
  PERSONA_REQUIRE_NUMPY();
  const std::string path = persona::testing::MakeTempDir("npz_numpy") + "/ours.npz";
  PERSONA_ASSERT_OK(WriteNpzFile(path, SampleContents()));
  const auto result = persona::testing::RunNumpy(
      "import sys, zipfile, numpy as np\n"
      "assert zipfile.ZipFile(sys.argv[1]).testzip() is None\n"
      "d = np.load(sys.argv[1])\n"
      "for k in sorted(d.files): print(k, d[k].dtype.str, d[k].shape, d[k].tolist())\n",
      {path});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  EXPECT_EQ(result.stdout_text,
            "gender <U7 () neutral\n"
            "mocap_frame_rate <i4 () 30\n"
            "poses <f4 (2, 2) [[1.0, 2.0], [3.0, 4.0]]\n"
            "trans <f8 (1, 3) [[0.5, 1.25, -3.0]]\n");
}

TEST(NpzTest, ReadsNumpyCompressedArchives) {
  PERSONA_REQUIRE_NUMPY();
  const std::string path = persona::testing::MakeTempDir("npz_numpy_in") + "/theirs.npz";
  const auto result = persona::testing::RunNumpy(
      "import sys, numpy as np\n"
      "np.savez_compressed(sys.argv[1], a=np.arange(1000, dtype=np.float32).reshape(10, 100),\n"
      "                    b=np.array([1, 2], dtype=np.int64), s=np.array('smplx2020'),\n"
      "                    flag=np.array([True, False]))\n",
      {path});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents contents, ReadNpzFile(path));
  ASSERT_EQ(contents.size(), 4u);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> a, contents["a"].ToFloats());
  ASSERT_EQ(a.size(), 1000u);
  EXPECT_EQ(a[999], 999.0f);
  EXPECT_THAT(contents["a"].shape, ElementsAre(10, 100));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<int64_t> b, contents["b"].ToInt64s());
  EXPECT_THAT(b, ElementsAre(1, 2));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string s, contents["s"].ToString());
  EXPECT_EQ(s, "smplx2020");
  EXPECT_EQ(contents["flag"].dtype, NpyDtype::kBool);
}

TEST(NpzTest, RefusesABombFromItsDeclaredSizesBeforeInflating) {
  PERSONA_REQUIRE_NUMPY();
  // 66 MB of zeros deflate to about 64 KB.
  const std::string path = persona::testing::MakeTempDir("npz_bomb") + "/bomb.npz";
  const auto result = persona::testing::RunNumpy(
      "import sys, numpy as np\n"
      "np.savez_compressed(sys.argv[1], poses=np.zeros((100000, 165), dtype=np.float32))\n",
      {path});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, ReadFileToString(path));
  ASSERT_LT(bytes.size(), 1u << 20);
  NpzLimits limits;
  limits.max_total_bytes = 8 << 20;
  EXPECT_THAT(ReadNpzBytes(bytes, "bomb.npz", limits),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("bomb.npz: its arrays declare 660"), HasSubstr("at most 8388608 allowed"))));
  // Within the limit the same archive reads.
  limits.max_total_bytes = 100 << 20;
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents contents, ReadNpzBytes(bytes, "bomb.npz", limits));
  EXPECT_THAT(contents.at("poses").shape, ElementsAre(100000, 165));
}

TEST(NpyTest, ReadsGestureLsmStatistics) {
  PERSONA_REQUIRE_FIXTURE(path, "beatx_2_330_std.npy");
  PERSONA_ASSERT_OK_AND_ASSIGN(NpyArray array, ReadNpyFile(path));
  EXPECT_EQ(array.DtypeString(), "<f4");
  EXPECT_THAT(array.shape, ElementsAre(330));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> values, array.ToFloats());
  EXPECT_NEAR(*std::min_element(values.begin(), values.end()), 1.5285934e-05f, 1e-10f);
}

TEST(FileIoTest, WritesAtomicallyAndReadsBack) {
  const std::string path = persona::testing::MakeTempDir("file_io") + "/f.bin";
  const std::string contents("a\0b", 3);
  PERSONA_ASSERT_OK(WriteStringToFile(path, contents));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string back, ReadFileToString(path));
  EXPECT_EQ(back, contents);
  EXPECT_THAT(ReadFileToString(persona::testing::MakeTempDir("file_io_dir")),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("directory")));
  EXPECT_EQ(Basename("a/b/2_scott.npz"), "2_scott.npz");
  EXPECT_EQ(Basename("x.npz"), "x.npz");
}

}  // namespace
}  // namespace persona
