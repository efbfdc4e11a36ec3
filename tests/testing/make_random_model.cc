// persona_make_random_model DIR [preset]: writes a model directory with
// random weights (for integration tests and trying the server before a
// model is trained).
#include <cstdio>
#include <cstdlib>
#include <string>

#include "tests/testing/random_model.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s DIR [small|paper]\n", argv[0]);
    return 2;
  }
  auto config = persona::testing::SmallTestConfig();
  if (argc > 2 && std::string(argv[2]) == "paper") {
    auto paper = persona::model::PaperConfig();
    paper.speakers = config.speakers;
    paper.default_speaker_id = config.default_speaker_id;
    config = paper;
  }
  const absl::Status status = persona::testing::WriteRandomModelDirectory(config, 1, argv[1]);
  if (!status.ok()) {
    std::fprintf(stderr, "%s\n", status.ToString().c_str());
    return EXIT_FAILURE;
  }
  return EXIT_SUCCESS;
}
