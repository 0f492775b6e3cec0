"""A slim search branch distilled from the Lite0 SiamRPN's search graph, for speed.

The teacher's search graph (EfficientNet-Lite0 stride-8 trunk + neck + search-side adjust) costs
about 16 ms a frame in tract. The student is a MobileNet-V1-like depth-wise separable stack with
the same contract (gray 255x255 in 0..1 -> xf [1,64,29,29]), trained to reproduce the teacher's
xf and, through the teacher's frozen head with the pair's template features, its foreground
probabilities and its regression. The template graph (run once per target) and the head stay the
teacher's, so the exported folder is a drop-in for `tend track --tracker siamrpn --model DIR`.

--teacher DIR (default ../models, the bundled Lite0 model) holds the teacher's graphs, reference
and card; the student goes to its own folder (the shipped one: ../models/distilled).

  python distill.py produce --out runs/distill --seed 32 --minutes 15         # crops + teacher outputs
  python distill.py train --cache runs/distill --val-cache runs/distill-val --out runs/student --minutes 62
  python distill.py export --ckpt runs/student/last.pt --out ../models/distilled  # graphs, card, reference
  python distill.py speed                                                     # onnxruntime, student vs teacher

Shards (OUT/dshard_<seed>_<n>.npz): z uint8 [n,127,127], x uint8 [n,255,255], zf float16 [n,64,5,5]
(teacher template graph), xf float16 [n,64,29,29] (teacher search graph), neg bool [n].
"""
import argparse
import glob
import json
import os
import shutil
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import EXEMPLAR, SEARCH, K, cbr, dw_xcorr  # noqa: E402
from produce import BoxSampler, add_pair_args  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
MODELS = os.path.join(HERE, "..", "models")


class DS(nn.Module):
    """Depth-wise k x k (stride s) + point-wise, each with BN and ReLU; residual when shapes agree."""

    def __init__(self, cin, cout, k=3, s=1, p=None):
        super().__init__()
        self.dw = cbr(cin, cin, k, p=k // 2 if p is None else p, groups=cin, s=s)
        self.pw = cbr(cin, cout, 1, act=False)
        self.res = cin == cout and s == 1 and (p is None or p == k // 2)

    def forward(self, x):
        y = self.pw(self.dw(x))
        return F.relu(y + x) if self.res else F.relu(y)


class Student(nn.Module):
    """gray [n,1,255,255] in 0..1 -> xf [n,64,29,29] (>= 0), stride 8 with the teacher's geometry.

    The stride-2 layers have no padding, which puts output i at input 2i+1 as the teacher's
    TF-"SAME" padding does (255 -> 127 -> 63 -> 31); the last depth-wise 3x3 without padding gives
    31 -> 29 as the teacher's search-side adjust does.
    """

    def __init__(self, w=(16, 32, 64, 96), c=64):
        super().__init__()
        self.widths = tuple(w)
        a, b, d, e = w
        self.body = nn.Sequential(
            cbr(1, a, 3, s=2),        # 127
            DS(a, b, s=2, p=0),       # 63
            DS(b, d),
            DS(d, e, s=2, p=0),       # 31, stride 8
            DS(e, e, k=5),
            DS(e, e, k=5),
        )
        self.adj = nn.Sequential(cbr(e, e, 3, groups=e), cbr(e, c, 1))  # 29

    def forward(self, g):
        return self.adj(self.body(g - 0.5))


# ---------------------------------------------------------------- the shipped head, in torch
def onnx_inits(path):
    import onnx
    from onnx import numpy_helper
    m = onnx.load(path)
    return m, {t.name: numpy_helper.to_array(t) for t in m.graph.initializer}


class TeacherHead(nn.Module):
    """The shipped head graph rebuilt in torch (depth-wise xcorr, then per output Conv1x1+ReLU, Conv1x1),
    frozen; checked against onnxruntime by `check_head`."""

    def __init__(self, path=os.path.join(MODELS, "siamrpn_head.onnx")):
        super().__init__()
        m, init = onnx_inits(path)
        convs = [n for n in m.graph.node if n.op_type == "Conv" and len(n.input) >= 2 and n.input[1] in init]
        outs = {o: n for n in m.graph.node for o in n.output}

        def chain(out_name):
            seq = []
            name = out_name
            while name in outs:
                n = outs[name]
                if n.op_type == "Conv" and n.input[1] in init:
                    seq.append(n)
                name = n.input[0]
            return list(reversed(seq))

        def mk(nodes):
            layers = []
            for i, n in enumerate(nodes):
                wt = init[n.input[1]]
                conv = nn.Conv2d(wt.shape[1], wt.shape[0], wt.shape[2], bias=len(n.input) > 2)
                conv.weight.data = torch.from_numpy(wt.copy())
                if len(n.input) > 2:
                    conv.bias.data = torch.from_numpy(init[n.input[2]].copy())
                layers.append(conv)
                if i + 1 < len(nodes):
                    layers.append(nn.ReLU())
            return nn.Sequential(*layers)

        assert len(convs) == 4, f"unexpected head graph: {len(convs)} weighted convs"
        self.cls = mk(chain("cls"))
        self.loc = mk(chain("loc"))
        self.requires_grad_(False)

    def forward(self, zf, xf):
        f = dw_xcorr(zf, xf)
        return self.cls(f), self.loc(f)


def ort_session(path, threads=1):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def check_head(path=os.path.join(MODELS, "siamrpn_head.onnx")):
    h = TeacherHead(path).eval()
    s = ort_session(path)
    rng = np.random.RandomState(0)
    zf = rng.rand(1, 64, 5, 5).astype(np.float32)
    xf = rng.rand(1, 64, 29, 29).astype(np.float32)
    c0, l0 = s.run(None, {"zf": zf, "xf": xf})
    with torch.no_grad():
        c1, l1 = h(torch.from_numpy(zf), torch.from_numpy(xf))
    d = max(np.abs(c0 - c1.numpy()).max(), np.abs(l0 - l1.numpy()).max())
    assert d < 1e-3, f"torch head differs from the ONNX head by {d}"
    return d


# ---------------------------------------------------------------- produce
def produce(a):
    from data import photo_list
    torch.set_num_threads(1)
    os.makedirs(a.out, exist_ok=True)
    st = ort_session(os.path.join(a.teacher, "siamrpn_template.onnx"))
    ss = ort_session(os.path.join(a.teacher, "siamrpn_search.onnx"))
    s = BoxSampler(sorted(glob.glob(a.recs)), photo_list(), 25, photo_share=a.photo_share,
                   neg_share=a.neg_share, seed=a.seed)
    rng = np.random.RandomState(a.seed)
    t0, n, total = time.time(), 0, 0
    while time.time() - t0 < a.minutes * 60:
        zs, xs, ns, zfs, xfs = [], [], [], [], []
        for _ in range(a.shard):
            z, x, _, ng, _ = s.sample_box(rng)
            zs.append(z)
            xs.append(x)
            ns.append(ng)
            zfs.append(st.run(None, {"z": z[None, None].astype(np.float32) / 255})[0][0].astype(np.float16))
            xfs.append(ss.run(None, {"x": x[None, None].astype(np.float32) / 255})[0][0].astype(np.float16))
        p = os.path.join(a.out, f"dshard_{a.seed}_{n:05d}.npz")
        np.savez(p + ".tmp.npz", z=np.stack(zs), x=np.stack(xs), zf=np.stack(zfs), xf=np.stack(xfs),
                 neg=np.array(ns))
        os.replace(p + ".tmp.npz", p)
        n += 1
        total += a.shard
        print(f"shard {n} pairs {total} t {time.time() - t0:.0f}s pairs/s {total / (time.time() - t0):.2f}",
              flush=True)


# ---------------------------------------------------------------- train
def losses(student, head, x, zf, xf_t):
    xf_s = student(x)
    l_feat = F.mse_loss(xf_s, xf_t)
    with torch.no_grad():
        c_t, r_t = head(zf, xf_t)
    c_s, r_s = head(zf, xf_s)
    # the foreground probability per anchor (softmax over bg/fg = sigmoid of the logit margin), which the
    # tracker's penalties, window and Tracking/Lost thresholds read; soft-target BCE leaves anchors
    # that both call background alone
    m_t = c_t[:, K:] - c_t[:, :K]
    m_s = c_s[:, K:] - c_s[:, :K]
    p_t = torch.sigmoid(m_t)
    l_cls = F.binary_cross_entropy_with_logits(m_s, p_t) - F.binary_cross_entropy_with_logits(m_t, p_t)
    # the regression where the teacher sees the target
    wgt = p_t.repeat(1, 4, 1, 1)
    l_loc = ((r_s - r_t).abs() * wgt).sum() / wgt.sum().clamp(min=1.0)
    return l_feat, l_cls, l_loc


def load_shard(p):
    with np.load(p) as d:
        return {k: d[k] for k in ("x", "zf", "xf")}


def train(a):
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    os.makedirs(a.out, exist_ok=True)
    hp = os.path.join(a.teacher, "siamrpn_head.onnx")
    print(f"# head rebuilt in torch, max abs diff vs onnxruntime {check_head(hp):.2e}", flush=True)
    head = TeacherHead(hp).eval()
    student = Student(tuple(a.widths))
    if a.init:
        student.load_state_dict(torch.load(a.init, map_location="cpu")["student"])
    opt = torch.optim.AdamW(student.parameters(), lr=a.lr, weight_decay=1e-4)
    rng = np.random.RandomState(a.seed)
    val_files = sorted(glob.glob(os.path.join(a.val_cache, "dshard_*.npz")))[:2] if a.val_cache else []
    val = [load_shard(p) for p in val_files]
    seen = {}
    pool = []
    t0 = time.time()
    step, samples = 0, 0
    hist = []
    total_s = a.minutes * 60

    def refresh():
        """New shards join the pool; past the cap a random one leaves, and one shard of the pool is swapped
        for a random one from disk, so that every shard written is drawn from, not only the newest."""
        files = sorted(glob.glob(os.path.join(a.cache, "dshard_*.npz")))
        new = [p for p in files if p not in seen]
        if not new and len(files) > len(pool):
            inpool = {p for p, _ in pool}
            out = [p for p in files if p not in inpool]
            new = [out[rng.randint(len(out))]] if out else []
        for p in new:
            try:
                pool.append((p, load_shard(p)))
                seen[p] = seen.get(p, 0) + 1
            except (OSError, ValueError, KeyError):
                pass
            while len(pool) > a.pool:
                pool.pop(rng.randint(len(pool) - 1))

    def validate():
        if not val:
            return None
        student.eval()
        out = []
        with torch.no_grad():
            for d in val:
                for i in range(0, len(d["x"]), 32):
                    x = torch.from_numpy(d["x"][i:i + 32][:, None]).float() / 255
                    zf = torch.from_numpy(d["zf"][i:i + 32]).float()
                    xf = torch.from_numpy(d["xf"][i:i + 32]).float()
                    out.append([float(v) for v in losses(student, head, x, zf, xf)])
        student.train()
        return np.mean(out, 0).tolist()

    refresh()
    while not pool:
        time.sleep(5)
        refresh()
    student.train()
    while True:
        el = time.time() - t0
        if el > total_s:
            break
        if step % 20 == 0:
            refresh()
        frac = el / total_s
        lr = a.lr * (min(1.0, (step + 1) / a.warmup) if a.warmup else 1.0) * 0.5 * (1 + np.cos(np.pi * frac))
        for g in opt.param_groups:
            g["lr"] = lr
        idx = []
        for _ in range(a.batch):
            j = rng.randint(len(pool))
            idx.append((j, rng.randint(len(pool[j][1]["x"]))))
        x = torch.from_numpy(np.stack([pool[j][1]["x"][i] for j, i in idx])[:, None]).float() / 255
        zf = torch.from_numpy(np.stack([pool[j][1]["zf"][i] for j, i in idx])).float()
        xf = torch.from_numpy(np.stack([pool[j][1]["xf"][i] for j, i in idx])).float()
        l_feat, l_cls, l_loc = losses(student, head, x, zf, xf)
        loss = l_feat + a.w_cls * l_cls + a.w_loc * l_loc
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        samples += a.batch
        if step % 50 == 0:
            print(f"step {step} samples {samples} t {el:.0f}s lr {lr:.2e} feat {l_feat.item():.4f} "
                  f"cls {l_cls.item():.4f} loc {l_loc.item():.4f} pool {len(pool)} shards {len(seen)}", flush=True)
        if step % 500 == 0:
            v = validate()
            hist.append({"step": step, "samples": samples, "t": el, "val": v})
            print(f"val step {step} feat/cls/loc {v}", flush=True)
            torch.save({"student": student.state_dict(), "step": step, "samples": samples, "t": el,
                        "hist": hist, "shards": len(seen), "widths": list(student.widths)},
                       os.path.join(a.out, "last.pt"))
    v = validate()
    hist.append({"step": step, "samples": samples, "t": time.time() - t0, "val": v})
    print(f"final val feat/cls/loc {v}", flush=True)
    torch.save({"student": student.state_dict(), "step": step, "samples": samples, "t": time.time() - t0,
                "hist": hist, "shards": len(seen), "widths": list(student.widths)}, os.path.join(a.out, "last.pt"))


# ---------------------------------------------------------------- export / speed
def export_student(student, path):
    student.eval()
    student.requires_grad_(False)
    x0 = torch.rand(1, 1, SEARCH, SEARCH)
    torch.onnx.export(student, (x0,), path, input_names=["x"], output_names=["xf"], opset_version=17,
                      dynamo=False, do_constant_folding=True)
    s = ort_session(path)
    with torch.no_grad():
        d = np.abs(s.run(None, {"x": x0.numpy()})[0] - student(x0).numpy()).max()
    return float(d)


def export(a):
    ck = torch.load(a.ckpt, map_location="cpu")
    student = Student(tuple(ck.get("widths", (16, 32, 64, 96))))
    student.load_state_dict(ck["student"])
    os.makedirs(a.out, exist_ok=True)
    for f in ("siamrpn_template.onnx", "siamrpn_head.onnx"):
        if os.path.abspath(os.path.join(a.teacher, f)) != os.path.abspath(os.path.join(a.out, f)):
            shutil.copy(os.path.join(a.teacher, f), os.path.join(a.out, f))
    d = export_student(student, os.path.join(a.out, "siamrpn_search.onnx"))
    print(f"exported; student search graph torch vs onnxruntime max abs diff {d:.2e}")
    meta = {"steps": ck["step"], "samples": ck["samples"], "minutes": round(ck["t"] / 60, 1),
            "shards_seen": ck.get("shards"), "held_out_losses_feat_cls_loc": ck["hist"][-1]["val"] if ck["hist"] else None,
            "params": sum(p.numel() for p in student.parameters()), "widths": list(student.widths)}
    if a.meta:
        with open(a.meta) as f:
            meta.update(json.load(f))
    write_reference(a.out, d, a.teacher)
    write_card(a.out, meta, a.teacher)
    print(json.dumps(meta))


def write_reference(out, search_diff, teacher):
    """siamrpn.reference.json for the folder: the shipped reference inputs through the folder's graphs
    (onnxruntime, 1 thread), in the layout `tests/model_reference.rs` reads."""
    import cv2
    with open(os.path.join(teacher, "siamrpn.reference.json")) as f:
        ref = json.load(f)
    st = ort_session(os.path.join(out, "siamrpn_template.onnx"))
    ss = ort_session(os.path.join(out, "siamrpn_search.onnx"))
    sh = ort_session(os.path.join(out, "siamrpn_head.onnx"))
    for p in ref["pairs"]:
        for k in ("z_png", "x_png"):
            src = os.path.join(teacher, p[k])
            if os.path.abspath(src) != os.path.abspath(os.path.join(out, p[k])):
                shutil.copy(src, os.path.join(out, p[k]))
        z = (cv2.imread(os.path.join(out, p["z_png"]), cv2.IMREAD_UNCHANGED).astype(np.float32) / 255)[None, None]
        x = (cv2.imread(os.path.join(out, p["x_png"]), cv2.IMREAD_UNCHANGED).astype(np.float32) / 255)[None, None]
        zf = st.run(None, {"z": z})[0]
        xf = ss.run(None, {"x": x})[0]
        cls, loc = sh.run(None, {"zf": zf, "xf": xf})
        flat = xf.reshape(-1).astype(np.float64)
        idx = p["xf_summary"]["indices"]
        p["zf"] = {"shape": list(zf.shape), "data": [round(float(v), 7) for v in zf.reshape(-1)]}
        p["xf_summary"] = {"shape": list(xf.shape), "sum": float(flat.sum()), "sum_sq": float((flat ** 2).sum()),
                           "indices": idx, "values": [float(flat[j]) for j in idx]}
        p["cls"] = {"shape": list(cls.shape), "data": [round(float(v), 6) for v in cls.reshape(-1)]}
        p["loc"] = {"shape": list(loc.shape), "data": [round(float(v), 6) for v in loc.reshape(-1)]}
    ref["torch_vs_onnxruntime_max_abs_diff"]["xf"] = search_diff
    ref["about"] = ref["about"].replace("Reference pairs for", "Reference pairs (search graph: distill.py) for", 1) \
        if "distill.py" not in ref["about"] else ref["about"]
    with open(os.path.join(out, "siamrpn.reference.json"), "w") as f:
        json.dump(ref, f)


def write_card(out, meta, teacher):
    with open(os.path.join(teacher, "siamrpn.json")) as f:
        card = json.load(f)
    if "teacher" not in card:
        card["teacher"] = {k: card.pop(k) for k in ("model", "training", "validation") if k in card}
    card["teacher"]["search_graph"] = "siamrpn_search.onnx of the bundled model (siamese-tracker/models)"
    card["model"] = ("SiamRPN (tend), distilled search branch: the template graph and the head are the teacher's "
                     "(EfficientNet-Lite0 stride-8 trunk, neck and slim depth-wise xcorr head, see 'teacher'); the "
                     "search graph is a depth-wise separable student (distill.py Student: conv3x3/2, then "
                     "dw+pw blocks, stride 8, widths " + str(meta.get("widths")) + ", then the 3x3 adjust to C=64) "
                     "trained to reproduce the teacher's search features and, through the head, its maps")
    card["input_normalisation"] = ("one gray channel 0..1, gray = (0.299R+0.587G+0.114B)/255; the template graph repeats "
                                   "it to 3 channels and applies ImageNet mean/std inside, the search graph subtracts "
                                   "0.5 inside")
    card["search_graph"] = {"input_normalisation": "one gray channel 0..1 (the graph subtracts 0.5 inside)",
                            "distillation": meta}
    with open(os.path.join(out, "siamrpn.json"), "w") as f:
        json.dump(card, f, indent=2)


def speed(a):
    import tempfile
    d = tempfile.mkdtemp()
    p = os.path.join(d, "student.onnx")
    export_student(Student(), p)
    x = np.random.rand(1, 1, SEARCH, SEARCH).astype(np.float32)
    for name, path in (("student", p), ("teacher", os.path.join(a.teacher, "siamrpn_search.onnx"))):
        s = ort_session(path)
        for _ in range(10):
            s.run(None, {"x": x})
        ts = []
        for _ in range(100):
            t = time.perf_counter()
            s.run(None, {"x": x})
            ts.append(time.perf_counter() - t)
        print(f"{name}: onnxruntime 1 thread median {1000 * np.median(ts):.2f} ms")
    print(f"student graph: {p}")


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("produce")
    add_pair_args(p, 31)
    t = sub.add_parser("train")
    t.add_argument("--cache", required=True)
    t.add_argument("--val-cache", default=None, help="shards from another producer seed, held out")
    t.add_argument("--out", required=True)
    t.add_argument("--init", default=None)
    t.add_argument("--minutes", type=float, default=60)
    t.add_argument("--batch", type=int, default=32)
    t.add_argument("--lr", type=float, default=3e-3)
    t.add_argument("--warmup", type=int, default=100)
    t.add_argument("--w-cls", type=float, default=10.0)
    t.add_argument("--w-loc", type=float, default=1.0)
    t.add_argument("--pool", type=int, default=120, help="shards kept in memory")
    t.add_argument("--threads", type=int, default=1)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--widths", type=int, nargs=4, default=[16, 32, 64, 96])
    e = sub.add_parser("export")
    e.add_argument("--ckpt", required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--meta", default=None, help="JSON file merged into the card's distillation record")
    sp = sub.add_parser("speed")
    for q in (p, t, e, sp):
        q.add_argument("--teacher", default=MODELS,
                       help="folder of the teacher's graphs, reference and card (default: the bundled model)")
    a = ap.parse_args()
    {"produce": produce, "train": train, "export": export, "speed": speed}[a.cmd](a)


if __name__ == "__main__":
    main()
