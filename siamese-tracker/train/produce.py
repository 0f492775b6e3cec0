"""Producer of cached backbone features (the backbone is frozen, so its output for a pair never changes).

  nice -n 10 python produce.py --out runs/cache --seed 11 --minutes 60

Loops: sample --shard pairs with data.PairSampler (pysot-style augmentation, negatives), run the frozen
Lite0 trunk (1 thread) on template (127) and search (255) crops, and write OUT/shard_<seed>_<n>.npz with
  zf: float16 [n,40,7,7]   (centre 7x7 of the 15x15 template map; the 1x1 neck commutes with the crop)
  xf: float16 [n,40,31,31]
  box: float32 [n,4]       target x1,y1,x2,y2 in search-crop pixels (for negatives: the distractor's box)
  neg: bool [n]
train.py --cache OUT trains neck + head on these shards while they appear; labels are drawn there.
"""
import argparse
import glob
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import Lite0S8
from data import PairSampler, photo_list


class BoxSampler(PairSampler):
    """PairSampler that returns the target box instead of anchor labels."""

    def sample_box(self, rng):
        neg = rng.rand() < self.neg_share
        out = None
        if self.photos and (not self.recs or rng.rand() < self.photo_share):
            out, src = self.photo_pair(rng, neg), 0
        else:
            if neg and rng.rand() > self.distractor_share and self.photos:
                out, src = self.photo_pair(rng, True), 0
            else:
                out, src = self.rec_pair(rng, neg), 1
                if out is None:
                    out, src = self.photo_pair(rng, neg), 0
        z, x, tb = out
        return z, x, tb, neg, src


def add_pair_args(ap, seed):
    """The options of a producer of pairs (this one and distill.py's)."""
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=seed)
    ap.add_argument("--shard", type=int, default=256)
    ap.add_argument("--minutes", type=float, default=60)
    ap.add_argument("--recs", default="/tmp/tend-siamrpn/rec/train_*")
    ap.add_argument("--photo-share", type=float, default=0.3)
    ap.add_argument("--neg-share", type=float, default=0.2)


def main():
    ap = argparse.ArgumentParser()
    add_pair_args(ap, 11)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--engine", default="ort", choices=["ort", "torch"],
                    help="ort: run the frozen trunk exported to ONNX in onnxruntime (~10x faster than torch on CPU)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    os.makedirs(a.out, exist_ok=True)
    bb = Lite0S8(pretrained=True).eval()
    bb.requires_grad_(False)
    if a.engine == "ort":
        import onnxruntime as ort
        p = os.path.join(a.out, f"trunk_{a.seed}.onnx")
        torch.onnx.export(bb, (torch.zeros(2, 1, 127, 127),), p, input_names=["g"], output_names=["f"],
                          dynamic_axes={"g": {0: "n", 2: "h", 3: "w"}, "f": {0: "n", 2: "fh", 3: "fw"}},
                          opset_version=17, dynamo=False)
        so = ort.SessionOptions()
        so.intra_op_num_threads = a.threads
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        sess = ort.InferenceSession(p, so, providers=["CPUExecutionProvider"])
        with torch.no_grad():
            t = torch.rand(3, 1, 255, 255)
            diff = np.abs(bb(t).numpy() - sess.run(None, {"g": t.numpy()})[0]).max()
        print(f"# trunk in onnxruntime, max abs diff vs torch {diff:.2e}", flush=True)
        run = lambda g: torch.from_numpy(sess.run(None, {"g": g.numpy()})[0])
    else:
        run = bb
    s = BoxSampler(sorted(glob.glob(a.recs)), photo_list(), 25, photo_share=a.photo_share,
                   neg_share=a.neg_share, seed=a.seed)
    rng = np.random.RandomState(a.seed)
    t0 = time.time()
    n = 0
    total = 0
    while time.time() - t0 < a.minutes * 60:
        zs, xs, bs, ns, ss = [], [], [], [], []
        for _ in range(a.shard):
            z, x, b, ng, src = s.sample_box(rng)
            zs.append(z); xs.append(x); bs.append(b); ns.append(ng); ss.append(src)
        zf, xf = [], []
        with torch.no_grad():
            for i in range(0, a.shard, 32):
                z = torch.from_numpy(np.stack(zs[i:i + 32])[:, None]).float().div_(255)
                x = torch.from_numpy(np.stack(xs[i:i + 32])[:, None]).float().div_(255)
                fz = run(z)
                l = (fz.shape[-1] - 7) // 2
                zf.append(fz[:, :, l:l + 7, l:l + 7].half().numpy())
                xf.append(run(x).half().numpy())
        p = os.path.join(a.out, f"shard_{a.seed}_{n:05d}.npz")
        np.savez(p + ".tmp.npz", zf=np.concatenate(zf), xf=np.concatenate(xf), box=np.stack(bs).astype(np.float32),
                 neg=np.array(ns), src=np.array(ss, dtype=np.int8))
        os.replace(p + ".tmp.npz", p)
        n += 1
        total += a.shard
        print(f"shard {n} pairs {total} t {time.time() - t0:.0f}s pairs/s {total / (time.time() - t0):.2f}", flush=True)


if __name__ == "__main__":
    main()
