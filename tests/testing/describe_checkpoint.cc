// persona_describe_checkpoint: prints the markdown table of every tensor in
// a checkpoint, with its shape in the small and paper presets (docs/
// checkpoint.md is generated with it; checkpoint_doc_test checks they agree).
#include <cstdio>
#include <map>
#include <set>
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
  std::set<std::string> names;
  for (const auto* preset : {&small, &paper}) {
    for (const auto& [name, shape] : *preset) names.insert(name);
  }
  auto shape_in = [](const std::map<std::string, std::string>& shapes, const std::string& name) {
    auto it = shapes.find(name);
    return it == shapes.end() ? "-" : it->second.c_str();
  };
  std::printf("| tensor | small | paper |\n|---|---|---|\n");
  for (const std::string& name : names) {
    std::printf("| `%s` | %s | %s |\n", name.c_str(), shape_in(small, name), shape_in(paper, name));
  }
  return 0;
}
