"""The NavOne network of navone-planner rebuilt in PyTorch, reading the same safetensors
weights (same tensor names and layouts), for two measurements:

    python3 bench/navone_torch.py parity DIR   # max |logits(torch) - logits(candle)|
    python3 bench/navone_torch.py time DIR --threads N --reps R   # median forward ms
    python3 bench/navone_torch.py serve DIR --threads N [--bf16]   # per stdin line N: N timed
        forwards (with --bf16 under CPU autocast to bf16); the line "diff": the largest
        |logit difference| of its forward from candle's f32 logits
    python3 bench/navone_torch.py train DIR --threads N --reps R --batch B   # training step

DIR is written by `navone-planner bench parity|model`: model.safetensors (weights with the
model config in its metadata, RON) and io.safetensors (inputs and candle's logits).
"""
import argparse
import json
import math
import re
import statistics
import sys
import time

import torch
import torch.nn.functional as F
from safetensors import safe_open
from safetensors.torch import load_file


def parse_ron_config(text):
    """The model config is flat RON: (key: value, ...). Enough of a parser for it."""
    body = text.strip()[1:-1]
    out = {}
    for key, value in re.findall(r"(\w+):\s*(\[[^\]]*\]|[^,]+)", body):
        value = value.strip()
        if value.startswith("["):
            out[key] = [int(v) for v in value[1:-1].split(",") if v.strip()]
        elif re.fullmatch(r"-?\d+", value):
            out[key] = int(value)
        elif re.fullmatch(r"-?[\d.]+(e-?\d+)?", value):
            out[key] = float(value)
        else:
            out[key] = value
    return out


def layer_norm(x, w, prefix, eps=1e-6):
    return F.layer_norm(x, (x.shape[-1],), w[prefix + ".weight"], w[prefix + ".bias"], eps)


def linear(x, w, prefix):
    return F.linear(x, w[prefix + ".weight"], w[prefix + ".bias"])


def attention(x, kv, w, prefix, heads, mask=None):
    b, n, d = x.shape
    dh = d // heads
    split = lambda t: t.reshape(b, t.shape[1], heads, dh).transpose(1, 2)
    q = split(linear(x, w, prefix + ".q"))
    k = split(linear(kv, w, prefix + ".k"))
    v = split(linear(kv, w, prefix + ".v"))
    att = q @ k.transpose(-1, -2) / math.sqrt(dh)
    if mask is not None:
        att = att + mask
    y = att.softmax(-1) @ v
    return linear(y.transpose(1, 2).reshape(b, n, d), w, prefix + ".out")


def mlp(x, w, prefix):
    return linear(F.gelu(linear(x, w, prefix + ".fc1")), w, prefix + ".fc2")


def rms(x):
    return x / torch.sqrt(x.pow(2).mean(-1, keepdim=True) + 1e-6)


def mix(sources, q):
    logits = torch.stack([(rms(v) * q).sum(-1, keepdim=True) for v in sources], 0)
    return (torch.stack(sources, 0) * logits.softmax(0)).sum(0)


def forward(c, w, inp, train=False):
    b = inp["rgb"].shape[0]
    g, p, d, s = c["grid"], c["patch"], c["dim"], c["grid"] // c["patch"]
    modalities = c.get("modalities", "All")
    if modalities == "Rgb":
        fused = inp["rgb"]
    else:
        sem = F.embedding(inp["sem"].long(), w["sem_embed.weight"]).permute(0, 3, 1, 2)
        fused = sem if modalities == "Sem" else torch.cat([inp["rgb"], inp["occ"], sem], 1)
    cin = fused.shape[1]
    patches = fused.reshape(b, cin, s, p, s, p).permute(0, 2, 4, 1, 3, 5).reshape(b, s * s, cin * p * p)
    pos = w["pos_embed"]
    h = linear(patches, w, "patch_embed") + pos
    pose = linear(inp["position"], w, "pose_position") + linear(inp["rotation"], w, "pose_rotation")
    h = h + pose[:, None, :]
    text = linear(inp["text"], w, "text_proj")
    mask = ((1.0 - inp["text_mask"]) * -1e9)[:, None, None, :]
    for i in range(c["cross_layers"]):
        pre = f"cross.{i}"
        kv = layer_norm(text, w, pre + ".norm_kv")
        h = h + attention(layer_norm(h, w, pre + ".norm_q"), kv, w, pre + ".attn", c["heads"], mask)
        h = h + mlp(layer_norm(h, w, pre + ".norm_mlp"), w, pre + ".mlp")

    def block(x, i):
        pre = f"encoder.layers.{i}"
        y = layer_norm(x, w, pre + ".norm_attn")
        x = x + attention(y, y, w, pre + ".attn", c["heads"])
        return x + mlp(layer_norm(x, w, pre + ".norm_mlp"), w, pre + ".mlp")

    L = c["encoder_layers"]
    if c["attention"] == "Standard":
        for i in range(L):
            h = block(h, i)
    else:
        bias = linear(pos, w, "encoder.spatial_query") if c["attention"] == "ArFullSq" else 0.0
        q = lambda k: w[f"encoder.depth_query.{k}"] + bias
        sources = [h]
        for i in range(L):
            x = h if i == 0 else mix(sources, q(i))
            sources.append(block(x, i))
        h = mix(sources, q(L))
    h = layer_norm(h, w, "encoder.norm")
    x = h.transpose(1, 2).reshape(b, d, s, s)
    for i, _ in enumerate(c["decoder_channels"]):
        pre = f"decoder.stages.{i}"
        x = F.conv_transpose2d(x, w[pre + ".up.weight"], w[pre + ".up.bias"], stride=2)
        x = F.batch_norm(x, w[pre + ".bn.running_mean"], w[pre + ".bn.running_var"], w[pre + ".bn.weight"], w[pre + ".bn.bias"], train, 0.1, 1e-5)
        x = F.relu(x)
    k = c["final_kernel"]
    return F.conv2d(x, w["decoder.head.weight"], w["decoder.head.bias"], padding=k // 2)


def objective(logits, path_t, goal_t, start_t, start_m):
    """navone-planner's training objective (planner/src/train/losses.rs)."""
    bce = F.binary_cross_entropy_with_logits
    path_l, goal_l = logits[:, :1], logits[:, 1:]
    p = torch.sigmoid(path_l)
    sobel = torch.tensor([[[-1., 0., 1.], [-2., 0., 2.], [-1., 0., 1.]], [[-1., -2., -1.], [0., 0., 0.], [1., 2., 1.]]])[:, None]
    g = F.conv2d(p, sobel, padding=1)
    grad = (g.pow(2).sum(1) + 1e-8).sqrt().mean()
    start = ((p - start_t).pow(2) * start_m).sum() / start_m.sum().clamp(min=1.0)
    avg = F.conv2d(p, torch.full((1, 1, 3, 3), 1.0 / 9.0), padding=1)
    erosion = F.relu(p - avg - 0.3).mean()
    return bce(path_l, path_t) + 5.0 * bce(goal_l, goal_t) + 0.1 * (0.2 * grad + 0.5 * start + 0.3 * erosion)


def train_steps(config, w, inp, batch, reps):
    """Median time of one AdamW step (forward in training mode, objective, backward,
    clipping at 1.0, update) on a batch made of the input repeated."""
    params = {k: v.clone().requires_grad_(not k.endswith(("running_mean", "running_var"))) for k, v in w.items()}
    inp = {k: v.repeat(batch, *([1] * (v.dim() - 1))) for k, v in inp.items()}
    g = config["grid"]
    gen = torch.Generator().manual_seed(0)
    targets = [torch.rand(batch, 1, g, g, generator=gen) for _ in range(4)]
    opt = torch.optim.AdamW([p for p in params.values() if p.requires_grad], lr=1e-4, weight_decay=0.05)

    def step():
        opt.zero_grad(set_to_none=True)
        loss = objective(forward(config, params, inp, train=True), *targets)
        loss.backward()
        torch.nn.utils.clip_grad_norm_([p for p in params.values() if p.requires_grad], 1.0)
        opt.step()

    step()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        step()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def load(dir):
    with safe_open(f"{dir}/model.safetensors", "pt") as f:
        config = parse_ron_config(f.metadata()["navone.model_config"])
    weights = load_file(f"{dir}/model.safetensors")
    io = load_file(f"{dir}/io.safetensors")
    return config, weights, io


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["parity", "time", "serve", "train"])
    ap.add_argument("dir")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--bf16", action="store_true", help="serve: forwards under torch.autocast('cpu', torch.bfloat16)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    config, w, io = load(a.dir)
    inp = {k: io[k] for k in ["rgb", "occ", "sem", "position", "rotation", "text", "text_mask"]}
    if a.mode == "train":
        ms = train_steps(config, w, inp, a.batch, a.reps)
        json.dump({"median_ms": ms, "samples_per_s": a.batch / (ms / 1e3), "threads": torch.get_num_threads()}, sys.stdout)
        return
    with torch.inference_mode():
        if a.mode == "parity":
            out = forward(config, w, inp)
            diff = (out - io["logits"]).abs().max().item()
            json.dump({"max_abs_diff": diff, "logit_scale": io["logits"].abs().max().item()}, sys.stdout)
        elif a.mode == "serve":
            # Each stdin line N asks for a block: one warm-up forward, then N timed ones, back
            # to back; their times (ms) go out on one line. The caller alternates these blocks
            # with blocks of its own runs, so that both see the same machine load.
            def run():
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=a.bf16):
                    return forward(config, w, inp).float()

            run()
            print("ready", flush=True)
            for line in sys.stdin:
                if line.strip() == "diff":
                    print((run() - io["logits"]).abs().max().item(), flush=True)
                    continue
                run()
                times = []
                for _ in range(int(line)):
                    t = time.perf_counter()
                    run()
                    times.append((time.perf_counter() - t) * 1e3)
                print(" ".join(str(t) for t in times), flush=True)
        else:
            forward(config, w, inp)
            times = []
            for _ in range(a.reps):
                t = time.perf_counter()
                forward(config, w, inp)
                times.append((time.perf_counter() - t) * 1e3)
            json.dump({"median_ms": statistics.median(times), "threads": torch.get_num_threads()}, sys.stdout)


if __name__ == "__main__":
    main()
