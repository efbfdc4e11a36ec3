// Before/after figures of the decoding-loop optimisations (docs/performance.md):
// one guided CMT step (conditional + unconditional, the engine's batch of
// one window) through the four per-part modules versus the grouped
// transformer, and the attention-shaped batched products through
// torch::matmul versus BatchedMatmul. One intra-op and one BLAS thread,
// random weights.
//
//   build/bin/persona_model_kernels_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cstdio>

#include "core/model/model_config.h"
#include "core/model/nn/grouped.h"
#include "core/model/nn/layers.h"
#include "core/model/nn/persona_net.h"
#include "core/model/torch_runtime.h"

namespace persona::model {
namespace {

ModelConfig ConfigOf(int64_t preset) { return preset == 0 ? SmallConfig() : PaperConfig(); }
const char* NameOf(int64_t preset) { return preset == 0 ? "small" : "paper"; }

// A guided step's inputs: 2 rows (conditional, unconditional) of one window.
struct StepInputs {
  torch::Tensor ids, speech, speaker, condition;
};

StepInputs MakeInputs(const ModelConfig& c) {
  torch::manual_seed(1);
  const int64_t tokens = c.tokens_per_window();
  return {torch::randint(0, c.rvq.num_codes + 1, {nn::kNumParts, 2, tokens}, torch::kLong),
          torch::randn({2, tokens, c.rvq.code_dim}), torch::zeros({2}, torch::kLong),
          torch::tensor({true, false})};
}

void BM_CmtStepPerPart(benchmark::State& state) {
  torch::InferenceMode guard;
  const ModelConfig c = ConfigOf(state.range(0));
  nn::PersonaNet net(c);
  net->eval();
  const StepInputs in = MakeInputs(c);
  for (auto _ : state) {
    for (int part = 0; part < nn::kNumParts; ++part) {
      benchmark::DoNotOptimize(net->cmt(part)(in.ids[part], in.speech, in.speaker, in.condition));
    }
  }
  state.SetLabel(NameOf(state.range(0)));
}
BENCHMARK(BM_CmtStepPerPart)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_CmtStepGrouped(benchmark::State& state) {
  torch::InferenceMode guard;
  const ModelConfig c = ConfigOf(state.range(0));
  nn::PersonaNet net(c);
  net->eval();
  std::vector<nn::ContentMaskedTransformer> parts;
  for (int part = 0; part < nn::kNumParts; ++part) parts.push_back(net->cmt(part));
  nn::GroupedContentTransformer grouped(parts, c.cmt);
  const StepInputs in = MakeInputs(c);
  for (auto _ : state) benchmark::DoNotOptimize(grouped.forward(in.ids, in.speech, in.speaker, in.condition));
  state.SetLabel(NameOf(state.range(0)));
}
BENCHMARK(BM_CmtStepGrouped)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// Attention scores of the grouped paper CMT: (parts x rows x heads) products
// of (L x 64) by (64 x L), L = 1 + 32 + 32 tokens.
torch::Tensor AttentionLeft() { return torch::randn({nn::kNumParts * 2 * 6, 65, 64}); }
torch::Tensor AttentionRight() { return torch::randn({nn::kNumParts * 2 * 6, 65, 64}); }

void BM_AttentionScoresTorchMatmul(benchmark::State& state) {
  torch::InferenceMode guard;
  const torch::Tensor a = AttentionLeft(), b = AttentionRight();
  for (auto _ : state) benchmark::DoNotOptimize(torch::matmul(a, b.transpose(-1, -2)));
}
BENCHMARK(BM_AttentionScoresTorchMatmul)->Unit(benchmark::kMicrosecond);

void BM_AttentionScoresBatchedMatmul(benchmark::State& state) {
  torch::InferenceMode guard;
  const torch::Tensor a = AttentionLeft(), b = AttentionRight();
  for (auto _ : state) benchmark::DoNotOptimize(nn::BatchedMatmul(a, b, /*transpose_b=*/true));
}
BENCHMARK(BM_AttentionScoresBatchedMatmul)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace persona::model

int main(int argc, char** argv) {
  // One intra-op and one BLAS thread, as the server's defaults on a small
  // machine: otherwise OpenBLAS's own pool competes for the cores.
  if (absl::Status status = persona::model::ConfigureTorchRuntime(1, 1); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.ToString().c_str());
    return 1;
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
