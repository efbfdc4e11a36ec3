// NumPy .npy arrays and .npz archives (a zip of "<name>.npy" members), read
// and written without numpy, so BEAT2 motion files and GestureLSM statistics
// load in C++ and the files we write load with np.load.
//
// Supported dtypes: '<f4', '<f8', '<i4', '<i8', '|u1', '|b1' and '<U<n>'
// (UTF-32 strings); C order only. Big-endian or Fortran-order arrays,
// object arrays and pickles are rejected with INVALID_ARGUMENT. All functions
// are thread-safe (they share no mutable state).
#ifndef PERSONA_CORE_UTIL_NPY_H_
#define PERSONA_CORE_UTIL_NPY_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace persona {

enum class NpyDtype { kFloat32, kFloat64, kInt32, kInt64, kUint8, kBool, kUnicode };

// numpy's descr for `dtype` ("<f4"); for kUnicode the character count is
// needed, so this returns "<U".
const char* NpyDtypeDescr(NpyDtype dtype);

// One n-dimensional array: dtype, shape and the raw little-endian bytes in C
// order. A value type; not synchronised.
struct NpyArray {
  NpyDtype dtype = NpyDtype::kFloat32;
  std::vector<int64_t> shape;  // Empty for a scalar (one element).
  std::string data;            // Raw little-endian bytes, C order.
  int unicode_chars = 0;       // Characters per element for kUnicode.

  // Product of `shape` (1 for a scalar).
  int64_t NumElements() const;
  // Bytes per element (4 * unicode_chars for kUnicode).
  int64_t ItemSize() const;
  // Human-readable dtype, as numpy prints it ("<f4", "<U9").
  std::string DtypeString() const;
  // "(1906, 165)", as numpy prints shapes.
  std::string ShapeString() const;

  static NpyArray FromFloats(std::vector<int64_t> shape, absl::Span<const float> values);
  static NpyArray FromDoubles(std::vector<int64_t> shape, absl::Span<const double> values);
  static NpyArray FromInt32(std::vector<int64_t> shape, absl::Span<const int32_t> values);
  // A numpy '<U' scalar holding the UTF-8 string `text` (invalid UTF-8
  // bytes become U+FFFD).
  static NpyArray FromString(const std::string& text);

  // The elements as float / double, converting from f4, f8, i4 and i8.
  // INVALID_ARGUMENT for other dtypes.
  absl::StatusOr<std::vector<float>> ToFloats() const;
  absl::StatusOr<std::vector<double>> ToDoubles() const;
  // The elements as int64, converting from i4, i8, u1 and b1.
  absl::StatusOr<std::vector<int64_t>> ToInt64s() const;
  // The UTF-8 text of a one-element '<U' array, trailing NULs removed.
  absl::StatusOr<std::string> ToString() const;
};

// Parses one .npy file. Errors are INVALID_ARGUMENT with messages starting
// with `name_for_errors`.
absl::StatusOr<NpyArray> ParseNpy(absl::string_view bytes, absl::string_view name_for_errors);
// Serialises `array` as .npy format version 1.0 (header padded to 64 bytes,
// as numpy writes it).
std::string SerializeNpy(const NpyArray& array);
// Reads one .npy file from disk.
absl::StatusOr<NpyArray> ReadNpyFile(const std::string& path);

// The values of `array` if it is a float array (<f4 or <f8) of shape
// (rows, cols), or (cols,) when rows < 0; INVALID_ARGUMENT starting with
// `name` and naming `key` otherwise. Integer arrays are refused: an integer
// pose array is a different file, not motion.
absl::StatusOr<std::vector<float>> FloatValuesOfShape(const NpyArray& array, absl::string_view name,
                                                      absl::string_view key, int64_t rows, int64_t cols);
absl::StatusOr<std::vector<double>> DoubleValuesOfShape(const NpyArray& array, absl::string_view name,
                                                        absl::string_view key, int64_t rows, int64_t cols);

// Array name (zip member name without ".npy") -> array.
using NpzContents = std::map<std::string, NpyArray>;

// Bounds on what reading an .npz may allocate. The members' sizes come from
// the zip's central directory, so a bomb (a small zip whose members inflate
// to gigabytes) is refused before anything is inflated; a member that
// inflates past its declared size is refused too.
struct NpzLimits {
  uint64_t max_total_bytes = uint64_t{4} << 30;  // All members, inflated.
};

// Reads an .npz archive, stored or deflated (np.savez and np.savez_compressed).
// NOT_FOUND when the file is missing; INVALID_ARGUMENT naming the file and
// the member for truncated or corrupt zips, bad arrays, and members
// declaring more than `limits` allow.
absl::StatusOr<NpzContents> ReadNpzFile(const std::string& path);
absl::StatusOr<NpzContents> ReadNpzBytes(absl::string_view bytes, absl::string_view name_for_errors,
                                         const NpzLimits& limits = {});
// Writes an uncompressed .npz (as np.savez does), one "<name>.npy" member per
// entry. The file is written to a temporary name and renamed into place.
absl::Status WriteNpzFile(const std::string& path, const NpzContents& contents);
absl::StatusOr<std::string> WriteNpzBytes(const NpzContents& contents);
// The same archive (stored members, as np.savez writes) handed to `emit` in
// chunks of at most `chunk_bytes`, so a large result never exists twice in
// memory: only `contents` and one chunk. `emit` returns false to stop
// (CANCELLED). OUT_OF_RANGE past 4 GiB (no zip64).
absl::Status WriteNpzChunks(const NpzContents& contents, size_t chunk_bytes,
                            absl::FunctionRef<bool(absl::string_view chunk)> emit);

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_NPY_H_
