// persona-client generate: batch jobs over Generate, one file or a folder,
// with a progress bar, bounded concurrency and a resumable output folder.
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include "absl/flags/declare.h"
#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "client/client_common.h"
#include "client/commands.h"
#include "client/motion_files.h"
#include "core/motion/motion_clip.h"
#include "core/util/file_io.h"
#include "nlohmann/json.hpp"
#include "proto/persona/v1/gesture_service.grpc.pb.h"

ABSL_DECLARE_FLAG(std::string, audio);
ABSL_DECLARE_FLAG(std::string, out);
ABSL_FLAG(int, concurrency, 2, "generate: files in flight at once");
ABSL_FLAG(std::string, format, "npz", "generate into a folder: the motion files' format, npz (BEAT2), bvh or glb");

namespace persona::client {
namespace {

namespace fs = std::filesystem;
constexpr size_t kUploadChunkBytes = 512 << 10;

bool IsAudioFile(const fs::path& path) {
  const std::string ext = absl::AsciiStrToLower(path.extension().string());
  return ext == ".wav" || ext == ".flac" || ext == ".ogg" || ext == ".oga" || ext == ".aiff" || ext == ".aif" ||
         ext == ".au" || ext == ".caf" || ext == ".mp3";
}

struct JobResult {
  absl::Status status;
  int64_t frames = 0;
  double audio_seconds = 0;
  double compute_seconds = 0;
};

JobResult RunOne(persona::v1::GestureService::Stub& stub, const fs::path& input, const fs::path& output,
                 MotionFileFormat format, const persona::v1::GenerationOptions& options) {
  JobResult result;
  auto bytes = ReadFileToString(input.string());
  if (!bytes.ok()) {
    result.status = bytes.status();
    return result;
  }
  grpc::ClientContext context;
  // A 10-minute file takes well under a minute of compute; allow plenty.
  context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Minutes(30)));
  auto stream = stub.Generate(&context);
  persona::v1::GenerateRequest request;
  *request.mutable_config()->mutable_options() = options;
  request.mutable_config()->set_result_format(persona::v1::RESULT_FORMAT_BEAT2_NPZ);
  request.mutable_config()->set_file_name(input.filename().string());
  bool ok = stream->Write(request);
  for (size_t offset = 0; ok && offset < bytes->size(); offset += kUploadChunkBytes) {
    persona::v1::GenerateRequest chunk;
    chunk.set_file_chunk(bytes->substr(offset, kUploadChunkBytes));
    ok = stream->Write(chunk);
  }
  stream->WritesDone();
  std::string npz;
  persona::v1::GenerateResponse response;
  while (stream->Read(&response)) {
    if (response.has_npz_chunk()) npz += response.npz_chunk();
    if (response.has_summary()) {
      result.frames = static_cast<int64_t>(response.summary().frames());
      result.audio_seconds = response.summary().audio_seconds();
      result.compute_seconds = response.summary().compute_seconds();
    }
  }
  const grpc::Status status = stream->Finish();
  if (!status.ok()) {
    result.status = absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
    return result;
  }
  // Check before writing: a resumed run trusts whatever is in the folder.
  absl::StatusOr<motion::MotionClip> clip = motion::ReadBeat2NpzBytes(npz, output.string());
  if (!clip.ok()) {
    result.status = clip.status();
    return result;
  }
  result.status = format == MotionFileFormat::kBeat2Npz ? WriteStringToFile(output.string(), npz)
                                                        : WriteMotionFile(output.string(), *clip, format);
  return result;
}

void PrintProgress(int done, int total, int failed, double elapsed) {
  constexpr int kWidth = 30;
  const int filled = total > 0 ? kWidth * done / total : kWidth;
  const double eta = done > 0 ? elapsed / done * (total - done) : 0;
  std::fprintf(stderr, "\r[%s%s] %d/%d files, %d failed, %.0f s elapsed, ETA %.0f s ",
               std::string(filled, '#').c_str(), std::string(kWidth - filled, '.').c_str(), done, total, failed,
               elapsed, eta);
  std::fflush(stderr);
}

}  // namespace

int RunGenerate() {
  const fs::path input = absl::GetFlag(FLAGS_audio);
  const fs::path out = absl::GetFlag(FLAGS_out);
  if (input.empty() || out.empty()) {
    std::fprintf(stderr,
                 "generate needs --audio=FILE_OR_DIR and --out=DIR (for one file also --out=FILE.npz|.bvh|.glb)\n");
    return 2;
  }
  absl::StatusOr<MotionFileFormat> format = ParseMotionFileFormat(absl::GetFlag(FLAGS_format));
  if (!format.ok()) {
    std::fprintf(stderr, "--format: %s\n", std::string(format.status().message()).c_str());
    return 2;
  }
  std::vector<fs::path> files;
  std::error_code error;
  const bool one_file = fs::is_regular_file(input, error);
  if (fs::is_directory(input, error)) {
    for (const auto& entry : fs::directory_iterator(input, error)) {
      if (entry.is_regular_file() && IsAudioFile(entry.path())) files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
  } else if (one_file) {
    files.push_back(input);
  } else {
    std::fprintf(stderr, "%s: no such file or folder\n", input.c_str());
    return EXIT_FAILURE;
  }
  persona::v1::GenerationOptions options;
  if (absl::Status status = FillGenerationOptions(&options); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.ToString().c_str());
    return 2;
  }
  // One audio file and --out naming a motion file: write exactly that file,
  // in the format its extension names. Otherwise --out is a folder.
  const absl::StatusOr<MotionFileFormat> out_file_format = MotionFileFormatOfPath(out.string());
  const bool out_is_file = one_file && out_file_format.ok() && !fs::is_directory(out, error);
  if (out_is_file) format = *out_file_format;
  const std::string extension(MotionFileExtension(*format));
  // Each output is named after its input's stem: two inputs that share one
  // (talk.wav, talk.flac) would overwrite each other's result.
  std::map<std::string, fs::path> by_stem;
  for (const fs::path& file : files) {
    auto [it, added] = by_stem.emplace(file.stem().string(), file);
    if (!added) {
      std::fprintf(stderr, "%s and %s would both write %s%s; rename one\n", it->second.c_str(), file.c_str(),
                   it->first.c_str(), extension.c_str());
      return 2;
    }
  }
  if (!out_is_file) fs::create_directories(out, error);
  // Resumable: in a folder, outputs that exist and load are kept.
  std::vector<std::pair<fs::path, fs::path>> jobs;
  int skipped = 0;
  for (const fs::path& file : files) {
    const fs::path target = out_is_file ? out : out / (file.stem().string() + extension);
    if (!out_is_file && fs::exists(target, error) && CheckMotionFile(target.string(), *format).ok()) {
      ++skipped;
      continue;
    }
    jobs.emplace_back(file, target);
  }
  auto channel = MakeChannelOrReport();
  if (channel == nullptr) return EXIT_FAILURE;
  auto stub = persona::v1::GestureService::NewStub(channel);
  std::atomic<size_t> next{0};
  absl::Mutex mu;
  int done = 0, failed = 0;
  int64_t frames = 0;
  double audio_seconds = 0, compute_seconds = 0;
  const absl::Time start = absl::Now();
  std::vector<std::thread> workers;
  const int concurrency = std::max(1, absl::GetFlag(FLAGS_concurrency));
  for (int w = 0; w < concurrency; ++w) {
    workers.emplace_back([&] {
      for (size_t i = next++; i < jobs.size(); i = next++) {
        JobResult result = RunOne(*stub, jobs[i].first, jobs[i].second, *format, options);
        absl::MutexLock lock(&mu);
        ++done;
        if (!result.status.ok()) {
          ++failed;
          std::fprintf(stderr, "\n%s: %s\n", jobs[i].first.c_str(), result.status.ToString().c_str());
        } else {
          frames += result.frames;
          audio_seconds += result.audio_seconds;
          compute_seconds += result.compute_seconds;
        }
        PrintProgress(done, static_cast<int>(jobs.size()), failed, absl::ToDoubleSeconds(absl::Now() - start));
      }
    });
  }
  for (auto& worker : workers) worker.join();
  const double wall = absl::ToDoubleSeconds(absl::Now() - start);
  std::fprintf(stderr, "\n%d generated, %d already done, %d failed, %.1f s of audio in %.1f s\n",
               done - failed, skipped, failed, audio_seconds, wall);
  if (JsonOutput()) {
    nlohmann::json json = {{"command", "generate"},     {"files", files.size()},   {"generated", done - failed},
                           {"skipped", skipped},        {"failed", failed},        {"frames", frames},
                           {"audio_seconds", audio_seconds},
                           {"realtime_factor", audio_seconds > 0 ? compute_seconds / audio_seconds : 0},
                           {"wall_seconds", wall}};
    std::printf("%s\n", json.dump().c_str());
  }
  return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}

}  // namespace persona::client
