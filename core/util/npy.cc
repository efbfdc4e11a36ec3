#include "core/util/npy.h"

#include <zip.h>
#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <memory>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"
#include "core/util/utf8.h"

namespace persona {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicSize = 6;
// Larger members are refused before allocating: BEAT2 files are a few MB,
// and a hostile zip must not make us allocate what its header claims.
constexpr uint64_t kMaxMemberBytes = uint64_t{2} << 30;
// Deflate cannot expand more than ~1032:1; bzip2 and others stay below this.
constexpr uint64_t kMaxCompressionRatio = 1100;

absl::Status Invalid(absl::string_view name, absl::string_view problem) {
  return absl::InvalidArgumentError(absl::StrCat(name, ": ", problem));
}

// ---- Header parsing: numpy writes a Python dict literal such as
// {'descr': '<f4', 'fortran_order': False, 'shape': (1906, 165), }

class HeaderParser {
 public:
  explicit HeaderParser(absl::string_view text) : text_(text) {}

  void SkipSpace() {
    while (pos_ < text_.size() && absl::ascii_isspace(static_cast<unsigned char>(text_[pos_]))) {
      ++pos_;
    }
  }
  bool Consume(char c) {
    SkipSpace();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  bool Peek(char c) {
    SkipSpace();
    return pos_ < text_.size() && text_[pos_] == c;
  }
  bool ParseQuoted(std::string* out) {
    SkipSpace();
    if (pos_ >= text_.size() || (text_[pos_] != '\'' && text_[pos_] != '"')) return false;
    const char quote = text_[pos_++];
    const size_t end = text_.find(quote, pos_);
    if (end == absl::string_view::npos) return false;
    *out = std::string(text_.substr(pos_, end - pos_));
    pos_ = end + 1;
    return true;
  }
  bool ParseWord(std::string* out) {
    SkipSpace();
    const size_t start = pos_;
    while (pos_ < text_.size() && absl::ascii_isalpha(static_cast<unsigned char>(text_[pos_]))) {
      ++pos_;
    }
    *out = std::string(text_.substr(start, pos_ - start));
    return !out->empty();
  }
  bool ParseInt(int64_t* out) {
    SkipSpace();
    const size_t start = pos_;
    while (pos_ < text_.size() && absl::ascii_isdigit(static_cast<unsigned char>(text_[pos_]))) {
      ++pos_;
    }
    // Trailing 'L' of Python 2 longs, as old numpy wrote them.
    const absl::string_view digits = text_.substr(start, pos_ - start);
    if (pos_ < text_.size() && text_[pos_] == 'L') ++pos_;
    return !digits.empty() && digits.size() <= 19 && absl::SimpleAtoi(digits, out);
  }

 private:
  absl::string_view text_;
  size_t pos_ = 0;
};

struct Header {
  std::string descr;
  bool fortran_order = false;
  std::vector<int64_t> shape;
};

absl::StatusOr<Header> ParseHeaderDict(absl::string_view text, absl::string_view name) {
  HeaderParser parser(text);
  Header header;
  bool have_descr = false, have_order = false, have_shape = false;
  if (!parser.Consume('{')) return Invalid(name, "npy header is not a dict");
  while (!parser.Consume('}')) {
    std::string key;
    if (!parser.ParseQuoted(&key) || !parser.Consume(':')) {
      return Invalid(name, "malformed npy header dict");
    }
    if (key == "descr") {
      if (!parser.ParseQuoted(&header.descr)) {
        return Invalid(name, "npy 'descr' is not a simple dtype string (structured arrays are not supported)");
      }
      have_descr = true;
    } else if (key == "fortran_order") {
      std::string word;
      if (!parser.ParseWord(&word) || (word != "True" && word != "False")) {
        return Invalid(name, "npy 'fortran_order' is not True or False");
      }
      header.fortran_order = word == "True";
      have_order = true;
    } else if (key == "shape") {
      if (!parser.Consume('(')) return Invalid(name, "npy 'shape' is not a tuple");
      while (!parser.Consume(')')) {
        int64_t dim = 0;
        if (!parser.ParseInt(&dim)) return Invalid(name, "npy 'shape' holds a non-integer");
        header.shape.push_back(dim);
        if (!parser.Consume(',') && !parser.Peek(')')) {
          return Invalid(name, "malformed npy 'shape' tuple");
        }
        if (header.shape.size() > 32) return Invalid(name, "npy 'shape' has more than 32 dimensions");
      }
      have_shape = true;
    } else {
      return Invalid(name, absl::StrCat("unexpected npy header key '", key, "'"));
    }
    if (!parser.Consume(',') && !parser.Peek('}')) return Invalid(name, "malformed npy header dict");
  }
  if (!have_descr || !have_order || !have_shape) {
    return Invalid(name, "npy header lacks 'descr', 'fortran_order' or 'shape'");
  }
  return header;
}

// Parses numpy's descr into dtype and unicode character count.
absl::Status ParseDescr(absl::string_view descr, absl::string_view name, NpyArray* array) {
  if (descr.size() < 3) return Invalid(name, absl::StrCat("unsupported dtype '", descr, "'"));
  const char order = descr[0];
  const absl::string_view type = descr.substr(1);
  if (order == '>') {
    return Invalid(name, absl::StrCat("big-endian dtype '", descr, "' is not supported"));
  }
  const bool one_byte = type == "u1" || type == "b1";
  if (!(order == '<' || (one_byte && (order == '|' || order == '=')))) {
    return Invalid(name, absl::StrCat("unsupported dtype '", descr, "'"));
  }
  if (type == "f4") {
    array->dtype = NpyDtype::kFloat32;
  } else if (type == "f8") {
    array->dtype = NpyDtype::kFloat64;
  } else if (type == "i4") {
    array->dtype = NpyDtype::kInt32;
  } else if (type == "i8") {
    array->dtype = NpyDtype::kInt64;
  } else if (type == "u1") {
    array->dtype = NpyDtype::kUint8;
  } else if (type == "b1") {
    array->dtype = NpyDtype::kBool;
  } else if (type[0] == 'U') {
    int chars = 0;
    if (!absl::SimpleAtoi(type.substr(1), &chars) || chars < 1 || chars > (1 << 20)) {
      return Invalid(name, absl::StrCat("unsupported dtype '", descr, "'"));
    }
    array->dtype = NpyDtype::kUnicode;
    array->unicode_chars = chars;
  } else {
    return Invalid(name, absl::StrCat("unsupported dtype '", descr, "'"));
  }
  return absl::OkStatus();
}

// Decodes UTF-8 into code points; malformed sequences become U+FFFD.
std::vector<uint32_t> DecodeUtf8(absl::string_view text) {
  std::vector<uint32_t> out;
  size_t i = 0;
  while (i < text.size()) {
    const unsigned char lead = static_cast<unsigned char>(text[i]);
    int extra = 0;
    uint32_t code_point = 0;
    if (lead < 0x80) {
      code_point = lead;
    } else if ((lead & 0xE0) == 0xC0) {
      extra = 1;
      code_point = lead & 0x1F;
    } else if ((lead & 0xF0) == 0xE0) {
      extra = 2;
      code_point = lead & 0x0F;
    } else if ((lead & 0xF8) == 0xF0) {
      extra = 3;
      code_point = lead & 0x07;
    } else {
      out.push_back(0xFFFD);
      ++i;
      continue;
    }
    bool ok = i + static_cast<size_t>(extra) < text.size();
    for (int k = 1; ok && k <= extra; ++k) {
      const unsigned char next = static_cast<unsigned char>(text[i + k]);
      if ((next & 0xC0) != 0x80) {
        ok = false;
      } else {
        code_point = (code_point << 6) | (next & 0x3F);
      }
    }
    if (!ok) {
      out.push_back(0xFFFD);
      ++i;
      continue;
    }
    out.push_back(code_point);
    i += 1 + extra;
  }
  return out;
}

template <typename T>
void AppendRaw(const T& value, std::string* out) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

template <typename T>
T LoadRaw(const char* bytes) {
  T value;
  std::memcpy(&value, bytes, sizeof(T));
  return value;
}

template <typename T>
NpyArray FromValues(NpyDtype dtype, std::vector<int64_t> shape, absl::Span<const T> values) {
  NpyArray array;
  array.dtype = dtype;
  array.shape = std::move(shape);
  array.data.assign(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
  return array;
}

// Converts the numeric elements of `array` to Out.
template <typename Out>
absl::StatusOr<std::vector<Out>> ConvertNumeric(const NpyArray& array, bool allow_small_ints) {
  const int64_t n = array.NumElements();
  if (n < 0 || static_cast<uint64_t>(n) * static_cast<uint64_t>(array.ItemSize()) != array.data.size()) {
    return absl::InvalidArgumentError(absl::StrCat("array of shape ", array.ShapeString(), " and dtype ",
                                                   array.DtypeString(), " holds ", array.data.size(),
                                                   " bytes"));
  }
  std::vector<Out> out(static_cast<size_t>(n));
  const char* bytes = array.data.data();
  for (int64_t i = 0; i < n; ++i) {
    switch (array.dtype) {
      case NpyDtype::kFloat32:
        out[i] = static_cast<Out>(LoadRaw<float>(bytes + 4 * i));
        break;
      case NpyDtype::kFloat64:
        out[i] = static_cast<Out>(LoadRaw<double>(bytes + 8 * i));
        break;
      case NpyDtype::kInt32:
        out[i] = static_cast<Out>(LoadRaw<int32_t>(bytes + 4 * i));
        break;
      case NpyDtype::kInt64:
        out[i] = static_cast<Out>(LoadRaw<int64_t>(bytes + 8 * i));
        break;
      case NpyDtype::kUint8:
      case NpyDtype::kBool:
        if (!allow_small_ints) {
          return absl::InvalidArgumentError(
              absl::StrCat("dtype ", array.DtypeString(), " is not a float or int32/int64 array"));
        }
        out[i] = static_cast<Out>(static_cast<unsigned char>(bytes[i]));
        break;
      case NpyDtype::kUnicode:
        return absl::InvalidArgumentError("a unicode array is not numeric");
    }
  }
  return out;
}

// RAII owners for libzip handles.
struct ZipDiscarder {
  void operator()(zip_t* archive) const { zip_discard(archive); }
};
struct ZipFileCloser {
  void operator()(zip_file_t* file) const { zip_fclose(file); }
};
using ZipPtr = std::unique_ptr<zip_t, ZipDiscarder>;
using ZipFilePtr = std::unique_ptr<zip_file_t, ZipFileCloser>;

std::string ZipErrorString(zip_error_t* error) {
  std::string text = zip_error_strerror(error);
  zip_error_fini(error);
  return text;
}

}  // namespace

const char* NpyDtypeDescr(NpyDtype dtype) {
  switch (dtype) {
    case NpyDtype::kFloat32:
      return "<f4";
    case NpyDtype::kFloat64:
      return "<f8";
    case NpyDtype::kInt32:
      return "<i4";
    case NpyDtype::kInt64:
      return "<i8";
    case NpyDtype::kUint8:
      return "|u1";
    case NpyDtype::kBool:
      return "|b1";
    case NpyDtype::kUnicode:
      return "<U";
  }
  return "?";
}

int64_t NpyArray::NumElements() const {
  int64_t n = 1;
  for (int64_t dim : shape) {
    if (dim < 0 || __builtin_mul_overflow(n, dim, &n)) return -1;
  }
  return n;
}

int64_t NpyArray::ItemSize() const {
  switch (dtype) {
    case NpyDtype::kFloat32:
    case NpyDtype::kInt32:
      return 4;
    case NpyDtype::kFloat64:
    case NpyDtype::kInt64:
      return 8;
    case NpyDtype::kUint8:
    case NpyDtype::kBool:
      return 1;
    case NpyDtype::kUnicode:
      return 4 * static_cast<int64_t>(unicode_chars);
  }
  return 1;
}

std::string NpyArray::DtypeString() const {
  if (dtype == NpyDtype::kUnicode) return absl::StrCat("<U", unicode_chars);
  return NpyDtypeDescr(dtype);
}

std::string NpyArray::ShapeString() const {
  if (shape.size() == 1) return absl::StrCat("(", shape[0], ",)");
  return absl::StrCat("(", absl::StrJoin(shape, ", "), ")");
}

NpyArray NpyArray::FromFloats(std::vector<int64_t> shape, absl::Span<const float> values) {
  return FromValues(NpyDtype::kFloat32, std::move(shape), values);
}

NpyArray NpyArray::FromDoubles(std::vector<int64_t> shape, absl::Span<const double> values) {
  return FromValues(NpyDtype::kFloat64, std::move(shape), values);
}

NpyArray NpyArray::FromInt32(std::vector<int64_t> shape, absl::Span<const int32_t> values) {
  return FromValues(NpyDtype::kInt32, std::move(shape), values);
}

NpyArray NpyArray::FromString(const std::string& text) {
  const std::vector<uint32_t> code_points = DecodeUtf8(text);
  NpyArray array;
  array.dtype = NpyDtype::kUnicode;
  // numpy gives the empty string dtype '<U1' holding one NUL.
  array.unicode_chars = std::max<int>(1, static_cast<int>(code_points.size()));
  array.data.assign(static_cast<size_t>(4 * array.unicode_chars), '\0');
  for (size_t i = 0; i < code_points.size(); ++i) {
    std::memcpy(&array.data[4 * i], &code_points[i], 4);
  }
  return array;
}

absl::StatusOr<std::vector<float>> NpyArray::ToFloats() const {
  return ConvertNumeric<float>(*this, /*allow_small_ints=*/false);
}

absl::StatusOr<std::vector<double>> NpyArray::ToDoubles() const {
  return ConvertNumeric<double>(*this, /*allow_small_ints=*/false);
}

absl::StatusOr<std::vector<int64_t>> NpyArray::ToInt64s() const {
  if (dtype == NpyDtype::kFloat32 || dtype == NpyDtype::kFloat64) {
    return absl::InvalidArgumentError(absl::StrCat("dtype ", DtypeString(), " is not an integer array"));
  }
  return ConvertNumeric<int64_t>(*this, /*allow_small_ints=*/true);
}

absl::StatusOr<std::string> NpyArray::ToString() const {
  if (dtype != NpyDtype::kUnicode) {
    return absl::InvalidArgumentError(absl::StrCat("dtype ", DtypeString(), " is not a unicode string"));
  }
  if (NumElements() != 1) {
    return absl::InvalidArgumentError(absl::StrCat("unicode array of shape ", ShapeString(),
                                                   " is not a single string"));
  }
  if (data.size() != static_cast<size_t>(ItemSize())) {
    return absl::InvalidArgumentError("unicode array has the wrong byte count");
  }
  std::string out;
  size_t chars = data.size() / 4;
  while (chars > 0 && LoadRaw<uint32_t>(data.data() + 4 * (chars - 1)) == 0) --chars;
  for (size_t i = 0; i < chars; ++i) AppendUtf8(LoadRaw<uint32_t>(data.data() + 4 * i), &out);
  return out;
}

absl::StatusOr<NpyArray> ParseNpy(absl::string_view bytes, absl::string_view name) {
  if (bytes.size() < kMagicSize + 4 || bytes.substr(0, kMagicSize) != absl::string_view(kMagic, kMagicSize)) {
    return Invalid(name, "not an npy file (bad magic)");
  }
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t header_length = 0;
  size_t header_start = 0;
  if (major == 1) {
    header_length = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
    header_start = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) return Invalid(name, "truncated npy header");
    header_length = LoadRaw<uint32_t>(bytes.data() + 8);
    header_start = 12;
  } else {
    return Invalid(name, absl::StrCat("unsupported npy format version ", major));
  }
  if (header_length > bytes.size() - header_start) return Invalid(name, "truncated npy header");
  PERSONA_ASSIGN_OR_RETURN(Header header,
                           ParseHeaderDict(bytes.substr(header_start, header_length), name));
  NpyArray array;
  PERSONA_RETURN_IF_ERROR(ParseDescr(header.descr, name, &array));
  if (header.fortran_order && header.shape.size() > 1) {
    return Invalid(name, "Fortran-order arrays are not supported");
  }
  array.shape = std::move(header.shape);
  const int64_t elements = array.NumElements();
  const absl::string_view payload = bytes.substr(header_start + header_length);
  uint64_t expected = 0;
  if (elements < 0 ||
      __builtin_mul_overflow(static_cast<uint64_t>(elements), static_cast<uint64_t>(array.ItemSize()),
                             &expected)) {
    return Invalid(name, absl::StrCat("npy shape ", array.ShapeString(), " is too large"));
  }
  if (payload.size() != expected) {
    return Invalid(name, absl::StrCat("npy data is ", payload.size(), " bytes, but dtype ", array.DtypeString(),
                                      " and shape ", array.ShapeString(), " need ", expected,
                                      payload.size() < expected ? " (truncated)" : ""));
  }
  array.data = std::string(payload);
  return array;
}

std::string NpyHeader(const NpyArray& array) {
  std::string shape;
  if (array.shape.size() == 1) {
    shape = absl::StrCat("(", array.shape[0], ",)");
  } else {
    shape = absl::StrCat("(", absl::StrJoin(array.shape, ", "), ")");
  }
  std::string dict =
      absl::StrCat("{'descr': '", array.DtypeString(), "', 'fortran_order': False, 'shape': ", shape, ", }");
  // numpy pads the header with spaces to a multiple of 64 bytes, ending '\n'.
  const size_t unpadded = kMagicSize + 4 + dict.size() + 1;
  const size_t padded = (unpadded + 63) / 64 * 64;
  dict.append(padded - unpadded, ' ');
  dict.push_back('\n');
  std::string out(kMagic, kMagicSize);
  out.push_back('\x01');
  out.push_back('\x00');
  AppendRaw(static_cast<uint16_t>(dict.size()), &out);
  out += dict;
  return out;
}

std::string SerializeNpy(const NpyArray& array) { return absl::StrCat(NpyHeader(array), array.data); }

absl::StatusOr<NpyArray> ReadNpyFile(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  return ParseNpy(bytes, path);
}

namespace {

absl::Status CheckFloatShape(const NpyArray& array, absl::string_view name, absl::string_view key, int64_t rows,
                             int64_t cols) {
  const std::vector<int64_t> expected = rows < 0 ? std::vector<int64_t>{cols} : std::vector<int64_t>{rows, cols};
  if (array.shape != expected) {
    const std::string wanted = rows < 0 ? absl::StrCat("(", cols, ",)") : absl::StrCat("(T,", cols, ")");
    return absl::InvalidArgumentError(absl::StrCat(name, ": '", key, "' has shape ", array.ShapeString(),
                                                   ", expected ", wanted,
                                                   rows >= 0 ? absl::StrCat(" with T=", rows) : ""));
  }
  if (array.dtype != NpyDtype::kFloat32 && array.dtype != NpyDtype::kFloat64) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": '", key, "' has dtype ", array.DtypeString(),
                                                   ", expected a float array (<f4 or <f8)"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<float>> FloatValuesOfShape(const NpyArray& array, absl::string_view name,
                                                      absl::string_view key, int64_t rows, int64_t cols) {
  PERSONA_RETURN_IF_ERROR(CheckFloatShape(array, name, key, rows, cols));
  return array.ToFloats();
}

absl::StatusOr<std::vector<double>> DoubleValuesOfShape(const NpyArray& array, absl::string_view name,
                                                        absl::string_view key, int64_t rows, int64_t cols) {
  PERSONA_RETURN_IF_ERROR(CheckFloatShape(array, name, key, rows, cols));
  return array.ToDoubles();
}

absl::StatusOr<NpzContents> ReadNpzBytes(absl::string_view bytes, absl::string_view name, const NpzLimits& limits) {
  // libzip opens zero bytes as an empty archive; np.load refuses them.
  if (bytes.empty()) return Invalid(name, "empty file, not an npz (zip) archive");
  zip_error_t error;
  zip_error_init(&error);
  zip_source_t* raw_source = zip_source_buffer_create(bytes.data(), bytes.size(), 0, &error);
  if (raw_source == nullptr) return Invalid(name, absl::StrCat("cannot read zip: ", ZipErrorString(&error)));
  ZipPtr archive(zip_open_from_source(raw_source, ZIP_RDONLY, &error));
  if (archive == nullptr) {
    zip_source_free(raw_source);
    return Invalid(name, absl::StrCat("not a valid npz (zip) file: ", ZipErrorString(&error)));
  }
  zip_error_fini(&error);
  const zip_int64_t entries = zip_get_num_entries(archive.get(), 0);
  // Everything the members declare, before any is inflated.
  uint64_t declared_bytes = 0;
  for (zip_int64_t i = 0; i < entries; ++i) {
    zip_stat_t stat;
    zip_stat_init(&stat);
    if (zip_stat_index(archive.get(), i, 0, &stat) == 0 && (stat.valid & ZIP_STAT_SIZE) != 0) {
      declared_bytes += std::min<uint64_t>(stat.size, kMaxMemberBytes + 1);
    }
  }
  if (declared_bytes > limits.max_total_bytes) {
    return Invalid(name, absl::StrCat("its arrays declare ", declared_bytes, " bytes in all; at most ",
                                      limits.max_total_bytes, " allowed here"));
  }
  NpzContents contents;
  for (zip_int64_t i = 0; i < entries; ++i) {
    zip_stat_t stat;
    zip_stat_init(&stat);
    if (zip_stat_index(archive.get(), i, 0, &stat) != 0 || (stat.valid & ZIP_STAT_NAME) == 0 ||
        (stat.valid & ZIP_STAT_SIZE) == 0) {
      return Invalid(name, absl::StrCat("cannot stat zip member ", i, ": ", zip_strerror(archive.get())));
    }
    std::string member = stat.name;
    if (!member.empty() && member.back() == '/') continue;  // A directory entry.
    const std::string member_context = absl::StrCat(name, ": member '", member, "'");
    const bool stored = (stat.valid & ZIP_STAT_COMP_METHOD) != 0 && stat.comp_method == ZIP_CM_STORE;
    const uint64_t compressed = (stat.valid & ZIP_STAT_COMP_SIZE) != 0 ? stat.comp_size : bytes.size();
    const uint64_t limit = stored ? bytes.size() : compressed * kMaxCompressionRatio + 1024;
    if (stat.size > kMaxMemberBytes || stat.size > limit) {
      return Invalid(member_context, absl::StrCat("declares an implausible size of ", stat.size, " bytes"));
    }
    ZipFilePtr file(zip_fopen_index(archive.get(), i, 0));
    if (file == nullptr) {
      return Invalid(member_context, absl::StrCat("cannot open: ", zip_strerror(archive.get())));
    }
    std::string data(stat.size, '\0');
    uint64_t done = 0;
    while (done < stat.size) {
      const zip_int64_t got = zip_fread(file.get(), data.data() + done, stat.size - done);
      if (got < 0) {
        return Invalid(member_context, absl::StrCat("read failed (truncated or corrupt zip): ",
                                                    zip_file_strerror(file.get())));
      }
      if (got == 0) break;
      done += static_cast<uint64_t>(got);
    }
    char extra;
    if (done != stat.size || zip_fread(file.get(), &extra, 1) != 0) {
      return Invalid(member_context, "size does not match the zip directory (truncated or corrupt zip)");
    }
    if (absl::EndsWith(member, ".npy")) member.resize(member.size() - 4);
    PERSONA_ASSIGN_OR_RETURN(NpyArray array, ParseNpy(data, member_context));
    if (!contents.emplace(member, std::move(array)).second) {
      return Invalid(name, absl::StrCat("duplicate array '", member, "'"));
    }
  }
  return contents;
}

absl::StatusOr<NpzContents> ReadNpzFile(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  return ReadNpzBytes(bytes, path);
}

absl::StatusOr<std::string> WriteNpzBytes(const NpzContents& contents) {
  // The one zip writer, gathered whole. Equal arrays give equal bytes.
  std::string out;
  PERSONA_RETURN_IF_ERROR(WriteNpzChunks(contents, size_t{1} << 20, [&out](absl::string_view chunk) {
    out.append(chunk.data(), chunk.size());
    return true;
  }));
  return out;
}

absl::Status WriteNpzFile(const std::string& path, const NpzContents& contents) {
  absl::StatusOr<std::string> bytes = WriteNpzBytes(contents);
  if (!bytes.ok()) return Annotate(bytes.status(), path);
  return WriteStringToFile(path, *bytes);
}

namespace {

// The zip fields np.savez writes for a stored member (no compression, no
// data descriptor, no extra fields), with WriteNpzBytes's fixed time.
constexpr uint16_t kZipVersion = 20;                   // 2.0: stored files.
constexpr uint16_t kZipDosTime = 0;                    // 00:00:00
constexpr uint16_t kZipDosDate = (40 << 9) | (1 << 5) | 1;  // 2020-01-01

void AppendU16(uint16_t value, std::string* out) { AppendRaw(value, out); }
void AppendU32(uint32_t value, std::string* out) { AppendRaw(value, out); }

// The fields a local header and its central directory entry share, from
// "version needed" to the name's length.
void AppendZipEntryFields(uint32_t crc, uint32_t size, const std::string& name, std::string* out) {
  AppendU16(kZipVersion, out);
  AppendU16(0, out);  // Flags.
  AppendU16(0, out);  // Stored.
  AppendU16(kZipDosTime, out);
  AppendU16(kZipDosDate, out);
  AppendU32(crc, out);
  AppendU32(size, out);  // Compressed size.
  AppendU32(size, out);  // Uncompressed size.
  AppendU16(static_cast<uint16_t>(name.size()), out);
  AppendU16(0, out);  // Extra field length.
}

}  // namespace

absl::Status WriteNpzChunks(const NpzContents& contents, size_t chunk_bytes,
                            absl::FunctionRef<bool(absl::string_view chunk)> emit) {
  if (chunk_bytes == 0) return absl::InvalidArgumentError("npz: chunk_bytes must be > 0");
  struct Member {
    std::string name, npy_header;
    const std::string* data;
    uint32_t crc, size, offset;
  };
  std::vector<Member> members;
  uint64_t offset = 0;
  for (const auto& [key, array] : contents) {
    if (array.NumElements() < 0 ||
        static_cast<uint64_t>(array.NumElements()) * static_cast<uint64_t>(array.ItemSize()) != array.data.size()) {
      return absl::InvalidArgumentError(absl::StrCat("npz: array '", key, "' of shape ", array.ShapeString(),
                                                     " and dtype ", array.DtypeString(), " holds ",
                                                     array.data.size(), " bytes"));
    }
    Member member{absl::StrCat(key, ".npy"), NpyHeader(array), &array.data, 0, 0, 0};
    const uint64_t size = member.npy_header.size() + array.data.size();
    // Without zip64 every size and offset must fit 32 bits.
    if (offset + 30 + member.name.size() + size > std::numeric_limits<uint32_t>::max()) {
      return absl::OutOfRangeError("npz: members past 4 GiB need zip64, which this writer does not write");
    }
    uLong crc = crc32(0L, Z_NULL, 0);
    crc = crc32(crc, reinterpret_cast<const Bytef*>(member.npy_header.data()),
                static_cast<uInt>(member.npy_header.size()));
    crc = crc32_z(crc, reinterpret_cast<const Bytef*>(array.data.data()), array.data.size());
    member.crc = static_cast<uint32_t>(crc);
    member.size = static_cast<uint32_t>(size);
    member.offset = static_cast<uint32_t>(offset);
    offset += 30 + member.name.size() + size;
    members.push_back(std::move(member));
  }

  // Bytes are gathered into `pending` and handed over chunk_bytes at a time;
  // array data is copied slice by slice, never as a whole.
  std::string pending;
  bool stopped = false;
  auto flush = [&](bool all) {
    while (!stopped && (pending.size() >= chunk_bytes || (all && !pending.empty()))) {
      const size_t n = std::min(chunk_bytes, pending.size());
      if (!emit(absl::string_view(pending).substr(0, n))) stopped = true;
      pending.erase(0, n);
    }
  };
  for (const Member& member : members) {
    AppendU32(0x04034b50, &pending);  // Local file header.
    AppendZipEntryFields(member.crc, member.size, member.name, &pending);
    pending += member.name;
    pending += member.npy_header;
    for (size_t at = 0; at < member.data->size() && !stopped;) {
      const size_t n = std::min(member.data->size() - at, chunk_bytes);
      pending.append(*member.data, at, n);
      at += n;
      flush(false);
    }
    flush(false);
  }
  const uint64_t directory_offset = offset;
  std::string directory;
  for (const Member& member : members) {
    AppendU32(0x02014b50, &directory);  // Central directory entry.
    AppendU16(kZipVersion, &directory);  // Version made by (MS-DOS).
    AppendZipEntryFields(member.crc, member.size, member.name, &directory);
    AppendU16(0, &directory);  // Comment length.
    AppendU16(0, &directory);  // Disk number.
    AppendU16(0, &directory);  // Internal attributes.
    AppendU32(0, &directory);  // External attributes.
    AppendU32(member.offset, &directory);
    directory += member.name;
  }
  const auto directory_size = static_cast<uint32_t>(directory.size());
  AppendU32(0x06054b50, &directory);  // End of central directory.
  AppendU16(0, &directory);
  AppendU16(0, &directory);
  AppendU16(static_cast<uint16_t>(members.size()), &directory);
  AppendU16(static_cast<uint16_t>(members.size()), &directory);
  AppendU32(directory_size, &directory);
  AppendU32(static_cast<uint32_t>(directory_offset), &directory);
  AppendU16(0, &directory);  // Comment length.
  pending += directory;
  flush(true);
  if (stopped) return absl::CancelledError("npz: the receiver stopped taking chunks");
  return absl::OkStatus();
}

}  // namespace persona
