"""Train the SiamRPN (see model.py, data.py) on the 2-core CPU.

  nice -n 10 python train.py --out runs/NAME --minutes 85 [--C 64] [--train-blocks 3,4] [--batch 32]

Losses as pysot: cls = 0.5*CE(pos) + 0.5*CE(neg) over the sampled anchors, loc = weighted L1 on positives
(weight 1/num_pos per pair), total = cls + 1.2*loc. AdamW, linear warm-up then cosine decay over the time budget.
Checkpoints: OUT/last.pt every --ckpt-every steps and OUT/step{N}.pt every --keep-every steps.
"""
import argparse
import glob
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import SiamRPN, K
from data import PairSampler, photo_list


def cls_loss(cls, label):
    b, _, h, w = cls.shape
    cls = cls.view(b, 2, K, h, w).permute(0, 2, 3, 4, 1).contiguous().view(-1, 2)
    logp = F.log_softmax(cls, dim=1)
    label = label.view(-1)
    pos = (label == 1).nonzero().squeeze(1)
    neg = (label == 0).nonzero().squeeze(1)
    lp = F.nll_loss(logp[pos], label[pos]) if pos.numel() else cls.sum() * 0
    ln = F.nll_loss(logp[neg], label[neg]) if neg.numel() else cls.sum() * 0
    return 0.5 * lp + 0.5 * ln


def loc_loss(loc, delta, weight):
    b, _, h, w = loc.shape
    diff = (loc.view(b, 4, K, h, w) - delta).abs().sum(dim=1)
    return (diff * weight).sum() / b


def loader_iter(sampler, batch, seed, workers):
    """Yield batches; with workers>0 a torch DataLoader (1 process) prefetches them."""
    if workers == 0:
        rng = np.random.RandomState(seed)
        while True:
            yield sampler.batch(batch, rng)
    else:
        class DS(torch.utils.data.IterableDataset):
            def __iter__(self):
                info = torch.utils.data.get_worker_info()
                rng = np.random.RandomState(seed + (info.id if info else 0) * 7919)
                while True:
                    yield sampler.batch(batch, rng)
        dl = torch.utils.data.DataLoader(DS(), batch_size=None, num_workers=workers, prefetch_factor=4,
                                         persistent_workers=True)
        yield from dl


class CachePool:
    """Cached backbone features from produce.py shards; grows while the producers run."""

    def __init__(self, d, S, cap):
        from data import AnchorTarget
        self.d, self.cap = d, cap
        self.target = AnchorTarget(S)
        self.loaded = set()
        self.zf, self.xf, self.box, self.neg = [], [], [], []
        self.n = 0
        self.total = 0

    def refresh(self):
        """Load new shards; beyond `cap` pairs drop the oldest shards (each has been reused most)."""
        new = 0
        for p in sorted(glob.glob(os.path.join(self.d, "shard_*.npz")), key=os.path.getmtime):
            if p in self.loaded or p.endswith(".tmp.npz"):
                continue
            try:
                f = np.load(p)
                zf, xf, box, neg = f["zf"], f["xf"], f["box"], f["neg"]
            except Exception:
                continue
            self.loaded.add(p)
            self.zf.append(zf); self.xf.append(xf); self.box.append(box); self.neg.append(neg)
            self.n += len(box)
            self.total += len(box)
            new += len(box)
        while self.n > self.cap and len(self.box) > 1:
            self.n -= len(self.box[0])
            del self.zf[0], self.xf[0], self.box[0], self.neg[0]
        if new:
            self.index = np.concatenate([np.stack([np.full(len(b), k), np.arange(len(b))], 1)
                                         for k, b in enumerate(self.box)])
        return new

    def batch(self, n, rng):
        sel = self.index[rng.randint(0, len(self.index), size=n)]
        zs, xs, cs, ds, ws, ns = [], [], [], [], [], []
        for k, i in sel:
            neg = bool(self.neg[k][i])
            c, d, w = self.target(self.box[k][i], rng, neg=neg)
            zs.append(self.zf[k][i]); xs.append(self.xf[k][i]); cs.append(c); ds.append(d); ws.append(w); ns.append(neg)
        return (np.stack(zs).astype(np.float32), np.stack(xs).astype(np.float32), np.stack(cs), np.stack(ds),
                np.stack(ws), np.array(ns))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--minutes", type=float, default=80)
    ap.add_argument("--max-steps", type=int, default=10 ** 9)
    ap.add_argument("--C", type=int, default=64)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--backbone-lr-mult", type=float, default=0.1)
    ap.add_argument("--wd", type=float, default=1e-4)
    ap.add_argument("--train-blocks", default="", help="e.g. 3,4: Lite0 blocks trained (BN stays frozen)")
    ap.add_argument("--recs", default="/tmp/tend-siamrpn/rec/train_*")
    ap.add_argument("--photo-share", type=float, default=0.3)
    ap.add_argument("--neg-share", type=float, default=0.2)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ckpt-every", type=int, default=50)
    ap.add_argument("--keep-every", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--resume", default=None)
    ap.add_argument("--cache", default=None, help="train on produce.py feature shards in this folder")
    ap.add_argument("--cache-min", type=int, default=1024, help="wait for this many cached pairs")
    ap.add_argument("--cache-cap", type=int, default=60000)
    ap.add_argument("--max-reuse", type=float, default=4.0,
                    help="wait for new shards while pairs seen > max-reuse x cached pairs (leaves CPU to produce.py)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    os.makedirs(a.out, exist_ok=True)
    log = open(os.path.join(a.out, "log.txt"), "a")

    def P(*s):
        line = " ".join(str(x) for x in s)
        print(line, flush=True)
        log.write(line + "\n")
        log.flush()

    blocks = [int(b) for b in a.train_blocks.split(",") if b.strip()]
    m = SiamRPN(C=a.C, pretrained=True)
    m.train_mode(blocks)
    with torch.no_grad():
        S = m(torch.zeros(1, 1, 127, 127), torch.zeros(1, 1, 255, 255))[0].shape[-1]
    m.train_mode(blocks)
    if a.cache:
        assert not blocks, "cached features need a frozen backbone"
        pool = CachePool(a.cache, S, a.cache_cap)
        while pool.refresh() == 0 or pool.n < a.cache_min:
            time.sleep(10)
        P(f"# cache: {pool.n} pairs at start; S={S}")
    else:
        rec_dirs = sorted(glob.glob(a.recs))
        photos = photo_list()
        t0 = time.time()
        sampler = PairSampler(rec_dirs, photos, S, photo_share=a.photo_share, neg_share=a.neg_share, seed=a.seed)
        P(f"# data: {len(sampler.recs)} recordings {rec_dirs[:1]}.., {len(sampler.photos)} photos, load {time.time() - t0:.1f}s; S={S}")
    bb = [p for p in m.backbone.parameters() if p.requires_grad]
    rest = [p for n, p in m.named_parameters() if not n.startswith("backbone.")]
    groups = [{"params": rest, "lr": a.lr}]
    if bb:
        groups.append({"params": bb, "lr": a.lr * a.backbone_lr_mult})
    opt = torch.optim.AdamW(groups, weight_decay=a.wd)
    base = [g["lr"] for g in opt.param_groups]
    step, seen = 0, 0
    seen0, total0 = 0, 0
    if a.resume:
        ck = torch.load(a.resume, map_location="cpu", weights_only=False)
        m.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        step, seen = ck["step"], ck["pairs_seen"]
        P(f"# resumed {a.resume} at step {step}, pairs seen {seen}")
    P(f"# args {json.dumps(vars(a))}")
    P(f"# trainable params: {sum(p.numel() for p in m.parameters() if p.requires_grad)}")
    budget = a.minutes * 60
    warm = 100
    t_start = time.time()
    seen_start = seen
    if a.cache:
        crng = np.random.RandomState(a.seed + step)

        def cache_iter():
            while True:
                yield pool.batch(a.batch, crng)
        it = cache_iter()
    else:
        it = loader_iter(sampler, a.batch, a.seed + step, a.workers)
    ema = None
    t_data = 0.0

    def save(path):
        torch.save({"model": m.state_dict(), "opt": opt.state_dict(), "step": step, "pairs_seen": seen, "C": a.C,
                    "train_blocks": blocks, "cache_pairs": pool.n if a.cache else None, "cache_pairs_loaded": pool.total if a.cache else None, "elapsed_s": time.time() - t_start, "args": vars(a)}, path + ".tmp")
        os.replace(path + ".tmp", path)

    while step < a.max_steps:
        el = time.time() - t_start
        if el > budget:
            break
        frac = min(el / budget, 1.0)
        f = min(1.0, (step + 1) / warm) * (0.02 + 0.98 * 0.5 * (1 + np.cos(np.pi * frac)))
        for g, b in zip(opt.param_groups, base):
            g["lr"] = b * f
        td = time.time()
        if a.cache:
            while seen - seen0 > a.max_reuse * (pool.total - total0) and time.time() - t_start < budget:
                time.sleep(5)
                if pool.refresh():
                    P(f"# cache: {pool.n} pairs")
        z, x, c, d, w, ng = next(it)
        t_data += time.time() - td
        c, d, w = torch.as_tensor(c), torch.as_tensor(d), torch.as_tensor(w)
        if a.cache:
            zf, xf = m.template(None, feat=torch.from_numpy(z)), m.search(None, feat=torch.from_numpy(x))
            if step % 20 == 0:
                if pool.refresh():
                    P(f"# cache: {pool.n} pairs")
        elif blocks:
            z = torch.as_tensor(z).float().div_(255)
            x = torch.as_tensor(x).float().div_(255)
            zf, xf = m.template(z), m.search(x)
        else:
            z = torch.as_tensor(z).float().div_(255)
            x = torch.as_tensor(x).float().div_(255)
            with torch.no_grad():
                fz, fx = m.backbone(z), m.backbone(x)
            zf, xf = m.template(None, feat=fz), m.search(None, feat=fx)
        cls, loc = m.head(zf, xf)
        lc = cls_loss(cls, c)
        ll = loc_loss(loc, d, w)
        loss = lc + 1.2 * ll
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_([p for g in opt.param_groups for p in g["params"]], 10.0)
        opt.step()
        step += 1
        seen += z.shape[0]
        v = np.array([loss.item(), lc.item(), ll.item()])
        ema = v if ema is None else 0.98 * ema + 0.02 * v
        if step % 10 == 0 or step <= 3:
            el = time.time() - t_start
            P(f"step {step} pairs {seen} t {el:.0f}s pairs/s {(seen - seen_start) / max(el, 1e-6):.1f} data {t_data / step:.2f}s/b "
              f"lr {opt.param_groups[0]['lr']:.2e} loss {v[0]:.3f} (ema {ema[0]:.3f} cls {ema[1]:.3f} loc {ema[2]:.3f})")
        if step % a.ckpt_every == 0:
            save(os.path.join(a.out, "last.pt"))
        if step % a.keep_every == 0:
            save(os.path.join(a.out, f"step{step}.pt"))
    save(os.path.join(a.out, "last.pt"))
    P(f"# done: steps {step} pairs {seen} wall {time.time() - t_start:.0f}s (this run: {seen - seen_start} pairs)")


if __name__ == "__main__":
    main()
