#!/usr/bin/python3
"""Eager PyTorch baseline for persona-bench's paper-preset window (a benchmark, not product code).

Does the work of one 128-frame window of the paper preset the way a plain
eager research implementation would (per-part nn.Modules, Python loops,
nn.TransformerEncoder with its inference fast path): a conv speech encoder
over the 82 frame features, 18 guided masked-decoding steps of four Content
Masked Transformers (8 layers, width 384, 6 heads, feed-forward 1024; the
conditional and unconditional rows batched; top 10 % filtering, Gumbel
sampling, confidence and random re-masking on the cosine schedule), 7 guided
Style Residual Transformer layers for three parts, and the four RVQ-VAE part
decoders (width 512, two upsampling stages of three dilated residual blocks)
on the summed codebook vectors. Weights are random: the cost is the same.

Prints one JSON object: the median seconds per window over --windows
measured windows (after one warm-up) and per second of a quality stream
(96 new frames per window). scripts/bench_vs_eager.py runs it beside
persona-bench and reports the ratios.
"""

import argparse
import json
import math
import statistics
import sys
import time

try:
    import torch
    from torch import nn
except ImportError:
    sys.exit("eager_baseline.py needs PyTorch for /usr/bin/python3 (Debian: apt-get install python3-torch)")

FRAMES, DOWNSAMPLE, FEATURES = 128, 4, 82
TOKENS = FRAMES // DOWNSAMPLE
CODES, CODE_DIM, QUANTIZERS = 512, 128, 8
DIM, LAYERS, HEADS, FF = 384, 8, 6, 1024
PART_DIMS = (78, 180, 57, 103)  # upper, hands, lower, face (Appendix D)
STYLED_PARTS = 3
STEPS, CMT_SCALE, SRT_SCALE, TOPK_FILTER, REMASK_RANDOM = 18, 4.0, 3.0, 0.9, 0.2
HOP_FRAMES = 96


def transformer():
    layer = nn.TransformerEncoderLayer(DIM, HEADS, FF, dropout=0.0, activation="gelu", batch_first=True,
                                       norm_first=True)
    return nn.TransformerEncoder(layer, LAYERS, norm=nn.LayerNorm(DIM), enable_nested_tensor=False)


class Head(nn.Module):
    def __init__(self, codes):
        super().__init__()
        self.dense, self.norm = nn.Linear(DIM, DIM), nn.LayerNorm(DIM)
        self.out = nn.Linear(DIM, codes) if codes else None

    def forward(self, x):
        h = self.norm(torch.nn.functional.gelu(self.dense(x.float())))
        return self.out(h) if self.out is not None else h


class ContentTransformer(nn.Module):
    def __init__(self):
        super().__init__()
        self.tokens = nn.Embedding(CODES + 1, DIM)
        self.speech = nn.Linear(CODE_DIM, DIM)
        self.speaker = nn.Embedding(2, DIM)
        self.segments = nn.Embedding(3, DIM)
        self.null_speech = nn.Parameter(torch.zeros(DIM))
        self.null_speaker = nn.Parameter(torch.zeros(DIM))
        self.positions = nn.Parameter(torch.randn(TOKENS, DIM) * 0.02)
        self.body, self.head = transformer(), Head(CODES)

    def forward(self, ids, speech, condition):
        dtype = self.positions.dtype
        c = condition.view(-1, 1, 1).to(dtype)
        speaker = c * self.speaker.weight[0].view(1, 1, -1) + (1 - c) * self.null_speaker.view(1, 1, -1)
        speech = c * self.speech(speech.to(dtype)) + (1 - c) * self.null_speech.view(1, 1, -1)
        seg = self.segments.weight
        x = torch.cat([speaker + seg[0], speech + self.positions + seg[1],
                       self.tokens(ids) + self.positions + seg[2]], 1)
        return self.head(self.body(x)[:, 1 + TOKENS:])


class StyleTransformer(nn.Module):
    def __init__(self):
        super().__init__()
        self.content = nn.Embedding(CODES, DIM)
        self.style = nn.Parameter(torch.randn(QUANTIZERS - 1, CODES, DIM) * 0.02)
        self.layer = nn.Embedding(QUANTIZERS - 1, DIM)
        self.null_style = nn.Parameter(torch.zeros(DIM))
        self.positions = nn.Parameter(torch.randn(TOKENS, DIM) * 0.02)
        self.body, self.head = transformer(), Head(0)

    def forward(self, history, layer, global_style, condition):
        c = condition.view(-1, 1).to(history.dtype)
        style = c * global_style.to(history.dtype) + (1 - c) * self.null_style.view(1, -1)
        layer_token = self.layer.weight[layer].view(1, 1, -1).expand(history.size(0), 1, DIM)
        x = torch.cat([style.unsqueeze(1), layer_token, history + self.positions], 1)
        hidden = self.head(self.body(x)[:, 2:])
        return hidden @ self.style[layer].float().t()


def res_blocks(width):
    blocks = []
    for dilation in (9, 3, 1):
        blocks.append(nn.Sequential(nn.ReLU(), nn.Conv1d(width, width, 3, padding=dilation, dilation=dilation),
                                    nn.ReLU(), nn.Conv1d(width, width, 1)))
    return blocks


class Residual(nn.Module):
    def __init__(self, block):
        super().__init__()
        self.block = block

    def forward(self, x):
        return x + self.block(x)


def decoder(out_dim, width=512):
    layers = [nn.Conv1d(CODE_DIM, width, 3, padding=1), nn.ReLU()]
    for _ in range(2):
        layers += [Residual(b) for b in res_blocks(width)]
        layers += [nn.Upsample(scale_factor=2, mode="linear", align_corners=False),
                   nn.Conv1d(width, width, 3, padding=1)]
    layers += [nn.Conv1d(width, width, 3, padding=1), nn.ReLU(), nn.Conv1d(width, out_dim, 3, padding=1)]
    return nn.Sequential(*layers)


class Window(nn.Module):
    def __init__(self):
        super().__init__()
        self.speech = nn.Sequential(nn.Conv1d(FEATURES, 256, 3, padding=1), nn.ReLU(),
                                    nn.Conv1d(256, 256, 4, stride=2, padding=1), nn.ReLU(),
                                    nn.Conv1d(256, CODE_DIM, 4, stride=2, padding=1))
        self.cmts = nn.ModuleList(ContentTransformer() for _ in PART_DIMS)
        self.srts = nn.ModuleList(StyleTransformer() for _ in range(STYLED_PARTS))
        self.codebooks = nn.Parameter(torch.randn(len(PART_DIMS), QUANTIZERS, CODES, CODE_DIM) * 0.02)
        self.decoders = nn.ModuleList(decoder(d) for d in PART_DIMS)

    @staticmethod
    def sample(logits, generator):
        k = math.ceil((1 - TOPK_FILTER) * logits.size(-1))
        values, indices = logits.topk(k, -1)
        uniform = torch.rand(values.shape, generator=generator).clamp(1e-20, 1 - 1e-7)
        choice = (values - torch.log(-torch.log(uniform))).argmax(-1, keepdim=True)
        return indices.gather(-1, choice).squeeze(-1)

    def content(self, part, speech, generator):
        cmt = self.cmts[part]
        ids = torch.full((1, TOKENS), CODES, dtype=torch.long)
        scores = torch.zeros(1, TOKENS)
        both = torch.tensor([True, False])
        for step in range(STEPS):
            t = step / (STEPS - 1)
            count = max(1, min(TOKENS, round(math.cos(math.pi / 2 * t) * TOKENS)))
            random_count = round(count * REMASK_RANDOM)
            priority = scores.clone()
            # The random share: candidates (not yet fixed) with the smallest draws.
            draw = torch.rand(TOKENS, generator=generator).masked_fill(scores[0].isinf(), 2.0)
            priority[0, draw.argsort()[:random_count]] = -math.inf
            mask = torch.zeros(1, TOKENS, dtype=torch.bool)
            mask[0, priority[0].argsort()[:count]] = True
            ids = ids.masked_fill(mask, CODES)
            logits = cmt(torch.cat([ids, ids]), torch.cat([speech, speech]), both).float()
            logits = logits[1:] + CMT_SCALE * (logits[:1] - logits[1:])
            predicted = self.sample(logits, generator)
            ids = torch.where(mask, predicted, ids)
            confidence = torch.exp(logits.gather(-1, predicted.unsqueeze(-1)).squeeze(-1) - logits.logsumexp(-1))
            scores = torch.where(mask, 0.6 * (1 - t) * 0.5 + 0.4 * confidence, torch.full_like(scores, math.inf))
        return ids

    def styles(self, part, content, generator):
        srt = self.srts[part]
        history = srt.content(content)
        style = torch.zeros(1, DIM)
        both = torch.tensor([True, False])
        layers = []
        for layer in range(QUANTIZERS - 1):
            logits = srt(torch.cat([history, history]), layer, torch.cat([style, style]), both).float()
            logits = logits[1:] + SRT_SCALE * (logits[:1] - logits[1:])
            predicted = self.sample(logits, generator)
            layers.append(predicted)
            history = history + srt.style[layer][predicted]
        return layers

    def forward(self, features, generator):
        speech = self.speech(features.transpose(1, 2)).transpose(1, 2)
        motion = []
        for part in range(len(PART_DIMS)):
            content = self.content(part, speech, generator)
            layers = [content] + (self.styles(part, content, generator) if part < STYLED_PARTS else [])
            latent = sum(self.codebooks[part, q][ids] for q, ids in enumerate(layers))
            motion.append(self.decoders[part](latent.transpose(1, 2)).transpose(1, 2))
        return torch.cat(motion, -1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--precision", choices=("fp32", "bf16"), default="fp32")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--windows", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(1)
    model = Window().eval()
    if args.precision == "bf16":  # The transformers, as persona-bench --precision=bf16 does.
        for module in list(model.cmts) + list(model.srts):
            module.to(torch.bfloat16)
            module.head.float()
    features = torch.randn(1, FRAMES, FEATURES)
    generator = torch.Generator().manual_seed(7)
    seconds = []
    with torch.inference_mode():
        for window in range(args.windows + 1):
            start = time.perf_counter()
            motion = model(features, generator)
            if window > 0:
                seconds.append(time.perf_counter() - start)
    assert motion.shape == (1, FRAMES, sum(PART_DIMS))
    median = statistics.median(seconds)
    print(json.dumps({"benchmark": "eager_baseline", "precision": args.precision, "threads": args.threads,
                      "torch": torch.__version__, "windows_measured": args.windows,
                      "window_seconds_median": median,
                      "compute_per_motion_second_streaming": median / (HOP_FRAMES / 30.0)}))


if __name__ == "__main__":
    main()
