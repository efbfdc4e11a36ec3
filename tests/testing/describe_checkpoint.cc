// persona_describe_checkpoint: prints the markdown table of every tensor in
// a checkpoint, with its shape in the small and paper presets (docs/
// checkpoint.md is generated with it; checkpoint_doc_test checks they agree).
#include <cstdio>
#include <map>
#include <string>

#include "absl/strings/str_join.h"
#include "core/model/checkpoint.h"

namespace {

std::map<std::string, std::string> Shapes(persona::model::ModelConfig config) {
  config.speakers = {{"1", "a", false}};
  config.default_speaker_id = "1";
  persona::model::nn::PersonaNet net(config);
  std::map<std::string, std::string> shapes;
  for (const auto& [name, record] : persona::model::ExportState(net, /*include_training_state=*/false).tensors) {
    shapes[name] = "(" + absl::StrJoin(record.shape, ", ") + ")";
  }
  return shapes;
}

}  // namespace

int main() {
  const auto small = Shapes(persona::model::SmallConfig());
  const auto paper = Shapes(persona::model::PaperConfig());
  std::printf("| tensor | small | paper |\n|---|---|---|\n");
  for (const auto& [name, shape] : paper) {
    auto it = small.find(name);
    std::printf("| `%s` | %s | %s |\n", name.c_str(), it == small.end() ? "-" : it->second.c_str(), shape.c_str());
  }
  return 0;
}
