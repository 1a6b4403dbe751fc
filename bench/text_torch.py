"""The text encoder in sentence-transformers, for `navone-planner bench model`: the same
model files (all-MiniLM-L6-v2: BERT, mean pooling, L2 normalisation, built by hand because
the folder holds only config, tokenizer and weights), timed on the sentences the bench sends.

    python3 bench/text_torch.py MODEL_DIR --threads N

Prints `ready` once loaded and warmed up. Each stdin line is a JSON list of sentences; for
each one, in order, it times `SentenceTransformer.encode` (what a Python user calls:
tokenise, forward, pooling) and the bare BERT forward on the already tokenised input
(PyTorch's kernels alone), and answers one JSON line:
`{"encode_ms": [...], "forward_ms": [...], "embeddings": [[...], ...]}`.
"""
import argparse
import json
import os
import sys
import time
import warnings

os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")
os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")
warnings.filterwarnings("ignore", category=DeprecationWarning)

import torch  # noqa: E402
from sentence_transformers import SentenceTransformer, models  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    bert = models.Transformer(a.dir)
    pool = models.Pooling(bert.get_embedding_dimension(), pooling_mode="mean")
    model = SentenceTransformer(modules=[bert, pool, models.Normalize()], device="cpu")
    model.eval()
    hf, tokenizer = bert.auto_model, bert.tokenizer
    with torch.inference_mode():
        model.encode("Go to the kitchen and stop by the sink.")
        print("ready", flush=True)
        for line in sys.stdin:
            out = {"encode_ms": [], "forward_ms": [], "embeddings": []}
            for s in json.loads(line):
                t = time.perf_counter()
                e = model.encode(s, convert_to_numpy=True)
                out["encode_ms"].append((time.perf_counter() - t) * 1e3)
                features = tokenizer(s, return_tensors="pt")
                t = time.perf_counter()
                hf(**features)
                out["forward_ms"].append((time.perf_counter() - t) * 1e3)
                out["embeddings"].append(e.tolist())
            print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
