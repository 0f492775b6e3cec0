"""Validation: track rendered recordings end to end with pysot's SiamRPN post-processing on the ONNX graphs.

  python val.py --models DIR --recs '/tmp/tend-siamrpn/rec/val_*' [--tune] [--out results.json]
  python val.py --ckpt runs/main/last.pt ...      (exports the checkpoint to a temp dir first)

Port of pysot/tracker/siamrpn_tracker.py (init/track, get_subwindow with mean padding, scale/ratio
penalty, cosine window, size lr, bbox clip) on gray frames. One-pass evaluation (OTB): init on the first
frame where the target's box is known, no re-init; frames without a ground-truth box are skipped in the
metrics. Success AUC = mean over thresholds linspace(0,1,21) of the share of frames with IoU > t;
precision = share of frames with centre error <= 20 px.
"""
import argparse
import glob
import json
import os
import sys
import tempfile
import time

import cv2
import numpy as np
import onnxruntime as ort

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import tracker_anchors, K, EXEMPLAR, SEARCH

DEFAULT_HP = {"penalty_k": 0.04, "window_influence": 0.44, "lr": 0.4}
CONTEXT = 0.5


class Net:
    def __init__(self, d, threads=1):
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        P = ["CPUExecutionProvider"]
        self.t = ort.InferenceSession(os.path.join(d, "siamrpn_template.onnx"), so, providers=P)
        self.s = ort.InferenceSession(os.path.join(d, "siamrpn_search.onnx"), so, providers=P)
        self.h = ort.InferenceSession(os.path.join(d, "siamrpn_head.onnx"), so, providers=P)

    def template(self, z):
        return self.t.run(None, {"z": z[None, None].astype(np.float32) / 255.0})[0]

    def track(self, zf, x):
        xf = self.s.run(None, {"x": x[None, None].astype(np.float32) / 255.0})[0]
        return self.h.run(None, {"zf": zf, "xf": xf})


def get_subwindow(im, pos, model_sz, original_sz, avg):
    """pysot SiameseTracker.get_subwindow for a 2-D gray image."""
    sz = original_sz
    H, W = im.shape
    c = (original_sz + 1) / 2
    xmin = np.floor(pos[0] - c + 0.5)
    xmax = xmin + sz - 1
    ymin = np.floor(pos[1] - c + 0.5)
    ymax = ymin + sz - 1
    lp = int(max(0., -xmin)); tp = int(max(0., -ymin))
    rp = int(max(0., xmax - W + 1)); bp = int(max(0., ymax - H + 1))
    xmin += lp; xmax += lp; ymin += tp; ymax += tp
    if any([tp, bp, lp, rp]):
        te = np.full((H + tp + bp, W + lp + rp), avg, np.uint8)
        te[tp:tp + H, lp:lp + W] = im
        patch = te[int(ymin):int(ymax + 1), int(xmin):int(xmax + 1)]
    else:
        patch = im[int(ymin):int(ymax + 1), int(xmin):int(xmax + 1)]
    if not np.array_equal(model_sz, original_sz):
        patch = cv2.resize(patch, (model_sz, model_sz))
    return patch


class SiamRPNTracker:
    def __init__(self, net, score_size, hp):
        self.net, self.S, self.hp = net, score_size, hp
        hw = np.hanning(score_size)
        self.window = np.tile(np.outer(hw, hw).flatten(), K)
        self.anchors = tracker_anchors(score_size)

    def init(self, img, bbox):
        x, y, w, h = bbox
        self.center = np.array([x + (w - 1) / 2, y + (h - 1) / 2])
        self.size = np.array([w, h], dtype=np.float64)
        wz = self.size[0] + CONTEXT * self.size.sum()
        hz = self.size[1] + CONTEXT * self.size.sum()
        sz = round(np.sqrt(wz * hz))
        self.avg = float(img.mean())
        self.zf = self.net.template(get_subwindow(img, self.center, EXEMPLAR, sz, self.avg))

    @staticmethod
    def _score(cls):
        s = cls.transpose(1, 2, 3, 0).reshape(2, -1).T  # (N,2)
        e = np.exp(s - s.max(1, keepdims=True))
        return (e / e.sum(1, keepdims=True))[:, 1]

    def _bbox(self, loc):
        d = loc.transpose(1, 2, 3, 0).reshape(4, -1)
        a = self.anchors
        d[0] = d[0] * a[:, 2] + a[:, 0]
        d[1] = d[1] * a[:, 3] + a[:, 1]
        d[2] = np.exp(d[2]) * a[:, 2]
        d[3] = np.exp(d[3]) * a[:, 3]
        return d

    def track(self, img):
        wz = self.size[0] + CONTEXT * self.size.sum()
        hz = self.size[1] + CONTEXT * self.size.sum()
        sz = np.sqrt(wz * hz)
        scale_z = EXEMPLAR / sz
        sx = sz * (SEARCH / EXEMPLAR)
        x = get_subwindow(img, self.center, SEARCH, round(sx), self.avg)
        cls, loc = self.net.track(self.zf, x)
        score = self._score(cls)
        pb = self._bbox(loc.astype(np.float64))

        def change(r):
            return np.maximum(r, 1. / r)

        def szf(w, h):
            pad = (w + h) * 0.5
            return np.sqrt((w + pad) * (h + pad))

        s_c = change(szf(pb[2], pb[3]) / szf(self.size[0] * scale_z, self.size[1] * scale_z))
        r_c = change((self.size[0] / self.size[1]) / (pb[2] / pb[3]))
        penalty = np.exp(-(r_c * s_c - 1) * self.hp["penalty_k"])
        pscore = penalty * score
        wi = self.hp["window_influence"]
        pscore = pscore * (1 - wi) + self.window * wi
        b = int(np.argmax(pscore))
        bbox = pb[:, b] / scale_z
        lr = penalty[b] * score[b] * self.hp["lr"]
        cx = bbox[0] + self.center[0]
        cy = bbox[1] + self.center[1]
        w = self.size[0] * (1 - lr) + bbox[2] * lr
        h = self.size[1] * (1 - lr) + bbox[3] * lr
        H, W = img.shape
        cx = max(0, min(cx, W)); cy = max(0, min(cy, H))
        w = max(10, min(w, W)); h = max(10, min(h, H))
        self.center = np.array([cx, cy]); self.size = np.array([w, h])
        return [cx - w / 2, cy - h / 2, w, h], float(score[b])


def iou(a, b):
    ax2, ay2, bx2, by2 = a[0] + a[2], a[1] + a[3], b[0] + b[2], b[1] + b[3]
    iw = max(0, min(ax2, bx2) - max(a[0], b[0]))
    ih = max(0, min(ay2, by2) - max(a[1], b[1]))
    i = iw * ih
    u = a[2] * a[3] + b[2] * b[3] - i
    return i / u if u > 0 else 0.0


def load_seq(d, kind):
    t = json.load(open(os.path.join(d, "truth.json")))
    frames = sorted(glob.glob(os.path.join(d, "frames", "*.jpg")))
    gts = []
    for f in t["frames"]:
        m = [m for m in f["machines"] if m["target"]][0]
        gts.append(m[kind]["bbox"])
    return frames, gts


class SeqCache:
    def __init__(self):
        self.c = {}

    def img(self, p):
        if p not in self.c:
            self.c[p] = cv2.cvtColor(cv2.imread(p, cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)
        return self.c[p]


def run_seq(net, S, hp, frames, gts, cache):
    start = next(i for i, g in enumerate(gts) if g is not None and g[2] >= 4 and g[3] >= 4)
    tr = SiamRPNTracker(net, S, hp)
    tr.init(cache.img(frames[start]), gts[start])
    ious, errs, scores = [], [], []
    t = time.time()
    n = 0
    for i in range(start + 1, min(len(frames), len(gts))):
        box, sc = tr.track(cache.img(frames[i]))
        n += 1
        g = gts[i]
        scores.append(sc)
        if g is None:
            continue
        ious.append(iou(box, g))
        errs.append(np.hypot(box[0] + box[2] / 2 - g[0] - g[2] / 2, box[1] + box[3] / 2 - g[1] - g[3] / 2))
    return np.array(ious), np.array(errs), n / max(time.time() - t, 1e-6)


def run_segments(net, S, hp, frames, gts, cache, min_len=10):
    """Re-init at the start of every run of frames where the target's box is known (>= min_len frames),
    track to its end: the tracker's core quality without the luck of re-finding a target that left."""
    n = min(len(frames), len(gts))
    I, E, F = [], [], []
    i = 0
    while i < n:
        if gts[i] is None or gts[i][2] < 4 or gts[i][3] < 4:
            i += 1
            continue
        j = i
        while j < n and gts[j] is not None:
            j += 1
        if j - i >= min_len:
            a, b, f = run_seq(net, S, hp, frames[i:j], gts[i:j], cache)
            I.append(a); E.append(b); F.append(f)
        i = j
    if not I:
        return np.zeros(0), np.zeros(0), 0.0
    return np.concatenate(I), np.concatenate(E), float(np.mean(F))


SEGMENTS = False


def metrics(ious, errs):
    th = np.linspace(0, 1, 21)
    auc = float(np.mean([(ious > t).mean() for t in th])) if len(ious) else 0.0
    prec = float((errs <= 20).mean()) if len(errs) else 0.0
    return {"auc": auc, "prec20": prec, "frames": int(len(ious))}


def evaluate(net, S, hp, seqs, cache):
    res = {}
    fps = []
    for kind in ("machine", "hmi"):
        I, E = [], []
        per = {}
        for name, (frames, gts) in seqs[kind].items():
            i, e, f = (run_segments if SEGMENTS else run_seq)(net, S, hp, frames, gts, cache)
            I.append(i); E.append(e); fps.append(f)
            per[name] = metrics(i, e)
        m = metrics(np.concatenate(I), np.concatenate(E))
        m["per_sequence"] = per
        res[kind] = m
    res["mean_auc"] = (res["machine"]["auc"] + res["hmi"]["auc"]) / 2
    res["fps_python_ort"] = float(np.median(fps))
    return res


_W = {}


def _winit(d, S, recs, threads, segments=False):
    global SEGMENTS
    SEGMENTS = segments
    _W["net"] = Net(d, threads)
    _W["S"] = S
    _W["seqs"] = load_seqs(recs)
    _W["cache"] = SeqCache()


def _weval(h):
    return h, evaluate(_W["net"], _W["S"], h, _W["seqs"], _W["cache"])


def load_seqs(recs):
    seqs = {"machine": {}, "hmi": {}}
    for r in sorted(glob.glob(recs)):
        for kind in seqs:
            seqs[kind][os.path.basename(r)] = load_seq(r, kind)
    return seqs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default=None)
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--recs", default="/tmp/tend-siamrpn/rec/val_*")
    ap.add_argument("--tune", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=1, help="rounds of the coordinate search")
    ap.add_argument("--procs", type=int, default=1, help="parallel processes for the search")
    ap.add_argument("--hp", default=None, help='JSON, e.g. {"penalty_k":0.04,"window_influence":0.44,"lr":0.4}')
    ap.add_argument("--segments", action="store_true",
                    help="re-init at the start of each run of frames with a known box (see run_segments)")
    a = ap.parse_args()
    global SEGMENTS
    SEGMENTS = a.segments
    d = a.models
    if a.ckpt:
        import torch
        torch.set_num_threads(a.threads)
        from model import SiamRPN
        from export import export
        ck = torch.load(a.ckpt, map_location="cpu", weights_only=False)
        m = SiamRPN(C=ck["C"], pretrained=False)
        m.load_state_dict(ck["model"])
        d = tempfile.mkdtemp(prefix="siamrpn-val-")
        export(m, d)
    card = json.load(open(os.path.join(d, "siamrpn.json")))
    S = card["score_size"]
    net = Net(d, a.threads)
    seqs = load_seqs(a.recs)
    cache = SeqCache()
    hp = dict(DEFAULT_HP)
    if a.hp:
        hp.update(json.loads(a.hp))
    out = {"default_hp": hp, "default": evaluate(net, S, hp, seqs, cache)}
    print("default", json.dumps(hp), f"machine auc {out['default']['machine']['auc']:.3f} p20 {out['default']['machine']['prec20']:.3f}"
          f" | hmi auc {out['default']['hmi']['auc']:.3f} p20 {out['default']['hmi']['prec20']:.3f}", flush=True)
    if a.tune:
        # coordinate search over the three pysot hyper-parameters, on the validation recordings only
        grid = {"penalty_k": [0.01, 0.04, 0.1, 0.2, 0.35], "window_influence": [0.2, 0.3, 0.44, 0.55],
                "lr": [0.2, 0.3, 0.4, 0.55, 0.7]}
        best, best_r = dict(hp), out["default"]
        tried = {json.dumps(hp, sort_keys=True): best_r["mean_auc"]}
        for rnd in range(a.rounds):
            for k in ("window_influence", "penalty_k", "lr"):
                todo = []
                for v in grid[k]:
                    h = dict(best); h[k] = v
                    if json.dumps(h, sort_keys=True) not in tried:
                        todo.append(h)
                if a.procs > 1:
                    import multiprocessing as mp
                    with mp.get_context("spawn").Pool(a.procs, _winit, (d, S, a.recs, a.threads, a.segments)) as pool:
                        results = pool.map(_weval, todo)
                else:
                    results = [(h, evaluate(net, S, h, seqs, cache)) for h in todo]
                for h, r in results:
                    key = json.dumps(h, sort_keys=True)
                    tried[key] = r["mean_auc"]
                    print("try", key, f"mean auc {r['mean_auc']:.3f} (m {r['machine']['auc']:.3f} h {r['hmi']['auc']:.3f})", flush=True)
                    if r["mean_auc"] > best_r["mean_auc"] + 1e-4:
                        best, best_r = h, r
        out["tuned_hp"] = best
        out["tuned"] = best_r
        out["tried"] = tried
        print("tuned", json.dumps(best), f"machine auc {best_r['machine']['auc']:.3f} p20 {best_r['machine']['prec20']:.3f}"
              f" | hmi auc {best_r['hmi']['auc']:.3f} p20 {best_r['hmi']['prec20']:.3f}", flush=True)
    if a.out:
        json.dump(out, open(a.out, "w"), indent=1)


if __name__ == "__main__":
    main()
