// Test helper: uploads a whole audio file on a Generate stream (the config
// message, the file in chunks, WritesDone), as persona-client does.
// Stateless; one stream per call.
#ifndef PERSONA_TESTS_SERVER_GENERATE_UPLOAD_H_
#define PERSONA_TESTS_SERVER_GENERATE_UPLOAD_H_

#include <grpcpp/grpcpp.h>

#include <string>

#include "absl/strings/string_view.h"
#include "proto/persona/v1/gesture_service.grpc.pb.h"

namespace persona::server {

using GenerateStream = grpc::ClientReaderWriter<persona::v1::GenerateRequest, persona::v1::GenerateResponse>;

// False when the server closed the stream before everything was written
// (its status then says why).
inline bool UploadForGeneration(GenerateStream& stream, const persona::v1::GenerateConfig& config,
                                absl::string_view file, size_t chunk_bytes) {
  persona::v1::GenerateRequest request;
  *request.mutable_config() = config;
  bool written = stream.Write(request);
  for (size_t offset = 0; written && offset < file.size(); offset += chunk_bytes) {
    persona::v1::GenerateRequest chunk;
    chunk.set_file_chunk(std::string(file.substr(offset, chunk_bytes)));
    written = stream.Write(chunk);
  }
  stream.WritesDone();
  return written;
}

}  // namespace persona::server

#endif  // PERSONA_TESTS_SERVER_GENERATE_UPLOAD_H_
