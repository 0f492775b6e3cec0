#!/usr/bin/env python3
"""OTB-protocol evaluation of tend's tracker against peers, all in the same run (issue 4 §5).

Setup (once; a separate venv, not /work/venv):

    python3 -m venv /work/venv-otb
    /work/venv-otb/bin/pip install -r siamese-tracker/bench/requirements.txt

Run (from the repository root; uses the existing release binary, builds nothing):

    /work/venv-otb/bin/python siamese-tracker/bench/otb_eval.py --label tend-ncc

Several tend variants in one run (extra arguments are appended to `tend track`):

    /work/venv-otb/bin/python siamese-tracker/bench/otb_eval.py \\
        --label tend-ncc --tend-args "" \\
        --label tend-siamrpn --tend-args "--tracker siamrpn"

Writes siamese-tracker/bench/otb_results.md (also printed), plots/{success,precision}_<group>.png,
and per-frame boxes / IoU as JSON under --work (default /tmp/tend-otb/raw).

Trackers: every tend variant (`tend track --frames DIR --init x,y,w,h --out FILE ARGS`), OpenCV
TrackerNano (NanoTrack v2 ONNX), CSRT and KCF (opencv-contrib). cv2.setNumThreads(1) for the
peers; Nano is additionally timed with 2 threads on the bag (speed only; its boxes are the same).
CSRT and KCF get frames scaled so that sqrt(w*h) of the init box is at most --peer-max-size
(128 px; as the original KCF code halves large targets): at full resolution KCF takes ~2 s a
frame on a 640x540 machine box. The resize is timed with the update; boxes are mapped back.

Sequences and ground truth:
- bag: the VOT bag sequence; the 8-value polygon becomes its axis-aligned bounding box.
- rendered: `tend sim record --seed S --preset P --format frames --size 960x540 --seconds 12`
  (seeds < 1000 only; >= 1000 are someone else's training data), cached under --work.
  Two targets per recording: the tended machine (`machine.bbox`) and its HMI (`hmi.bbox`).
  Init frame: the first frame where the target is fully visible (visible >= 0.99); a machine
  taller than the frame never is, so otherwise the first frame whose visible share is at least
  0.9 x the recording's maximum. Frames before the init frame are not used.

Metrics (per tracker, per group bag / machine / hmi):
- success AUC: IoU thresholds 0..1 in 21 steps, share of frames after the init frame with
  ground truth present (bbox not null) whose IoU > t; AUC = mean over thresholds. A lost
  output (tend: 0,0,0,0; peer: ok=False) has IoU 0 and infinite centre error. Curves are
  computed per sequence and averaged over the group's sequences (OTB style). The rendered truth
  is the part of the target inside the frame, so every tracker's box is clipped to the frame
  before scoring (raw boxes are kept in the JSON).
- precision @20 px: share of those frames whose centre distance <= 20 px.
- lost and found (every rendered sequence; in practice the lost-and-found and pan presets):
  the target is "gone" on frames where its bbox is null (< 2 % in view) or visible < 0.05, and
  "back" on the first later frame with visible >= 0.5. A gone event (present -> gone after the
  init frame) is "reported lost" when the tracker reports lost on one of the 6 frames from the
  first gone frame to 5 frames later. A back event is "re-found" when IoU > 0.5 on one of the
  11 frames from the back frame to 10 frames later (events with fewer frames left are skipped).
  "false lost" = share of frames with visible >= 0.5 on which the tracker reports lost.
- fps: peers: frames / summed `update` time (decoding excluded); tend: the figure it prints
  on stderr (update + re-detection; decode and grey conversion excluded). Median over the
  group's sequences.
"""

from __future__ import annotations

import argparse
import atexit
import datetime as dt
import json
import os
import platform
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BENCH = Path(__file__).resolve().parent

GONE_VISIBLE = 0.05   # below this visible share (or bbox null) the target is gone
BACK_VISIBLE = 0.5    # at or above this it is back (and counts for "false lost")
LOST_WINDOW = 5       # frames after leaving in which "lost" must be reported
REFOUND_WINDOW = 10   # frames after coming back in which IoU > 0.5 must be reached
REFOUND_IOU = 0.5
THRESH_IOU = [i / 20 for i in range(21)]
THRESH_PX = list(range(0, 51))


def die(msg: str) -> None:
    print(f"otb_eval: error: {msg}", file=sys.stderr)
    sys.exit(2)


try:
    import cv2
    import numpy as np
except ImportError as e:  # pragma: no cover
    die(f"{e}; install the requirements: pip install -r {BENCH / 'requirements.txt'}")


# ----------------------------------------------------------------------------- geometry

def iou(a, b) -> float:
    if a is None or b is None or a[2] <= 0 or a[3] <= 0 or b[2] <= 0 or b[3] <= 0:
        return 0.0
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def centre_err(a, b) -> float:
    if a is None or b is None or a[2] <= 0 or a[3] <= 0:
        return float("inf")
    return float(np.hypot(a[0] + a[2] / 2 - b[0] - b[2] / 2, a[1] + a[3] / 2 - b[1] - b[3] / 2))


# ----------------------------------------------------------------------------- sequences

class Seq:
    """One target in one recording. `gt[i]`/`vis[i]` for every frame i; frames[init:] are used."""

    def __init__(self, name, group, frames, gt, vis, init):
        self.name, self.group, self.frames, self.gt, self.vis, self.init = name, group, frames, gt, vis, init
        img = cv2.imread(str(frames[0]), cv2.IMREAD_COLOR)
        if img is None:
            die(f"{frames[0]}: not a readable image")
        self.size = (img.shape[1], img.shape[0])


def clip(b, size):
    """The part of box b inside the frame (the ground truth is clipped the same way)."""
    if b is None:
        return None
    x1, y1 = max(0.0, b[0]), max(0.0, b[1])
    x2, y2 = min(float(size[0]), b[0] + b[2]), min(float(size[1]), b[1] + b[3])
    return [x1, y1, x2 - x1, y2 - y1] if x2 > x1 and y2 > y1 else None


def load_bag(path: Path) -> Seq:
    gt_file = path / "groundtruth.txt"
    if not gt_file.is_file():
        die(f"{gt_file}: missing (the VOT bag sequence; --bag)")
    frames = sorted(p for p in path.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    gt = []
    for line in gt_file.read_text().split("\n"):
        if not line.strip():
            continue
        v = [float(x) for x in line.replace("\t", ",").split(",")]
        if len(v) == 4:
            gt.append(v)
        else:
            xs, ys = v[0::2], v[1::2]
            gt.append([min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)])
    if len(gt) != len(frames):
        die(f"{path}: {len(frames)} images but {len(gt)} ground-truth lines")
    return Seq("bag", "bag", frames, gt, [1.0] * len(gt), 0)


def render(tend: Path, work: Path, seed: int, preset: str, size: str, seconds: float) -> Path:
    out = work / "recordings" / f"{preset}-s{seed}-{size}-{seconds:g}s"
    if (out / "truth.json").is_file() and (out / "frames").is_dir():
        return out
    if out.exists():
        shutil.rmtree(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [str(tend), "sim", "record", "--seed", str(seed), "--out", str(out), "--preset", preset,
           "--format", "frames", "--size", size, "--seconds", f"{seconds:g}"]
    print(f"  rendering: {' '.join(cmd)}", file=sys.stderr)
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        die(f"`{' '.join(cmd)}` failed ({r.returncode}):\n{r.stderr[-2000:]}")
    return out


def load_recording(rec: Path, label: str) -> list[Seq]:
    truth = json.loads((rec / "truth.json").read_text())
    frames = sorted((rec / "frames").iterdir())
    tf = truth["frames"]
    if len(tf) != len(frames):
        die(f"{rec}: {len(frames)} frames but {len(tf)} in truth.json")
    seqs = []
    for part in ("machine", "hmi"):
        gt, vis = [], []
        for f in tf:
            m = [m for m in f["machines"] if m.get("target")]
            if len(m) != 1:
                die(f"{rec}: frame {f.get('index')}: {len(m)} target machines")
            o = m[0][part]
            b = o.get("bbox")
            gt.append(None if b is None else [float(x) for x in b])
            vis.append(float(o.get("visible") or 0.0) if b is not None else 0.0)
        ok = [i for i, b in enumerate(gt) if b is not None and b[2] >= 8 and b[3] >= 8]
        if not ok:
            print(f"  {rec.name}/{part}: target never in view; skipped", file=sys.stderr)
            continue
        full = [i for i in ok if vis[i] >= 0.99]
        if full:
            init = full[0]
        else:
            top = max(vis[i] for i in ok)
            init = next(i for i in ok if vis[i] >= 0.9 * top)
        seqs.append(Seq(f"{label}/{part}", part, frames, gt, vis, init))
    return seqs


# ----------------------------------------------------------------------------- trackers

class Result:
    def __init__(self, boxes, lost, fps, note=""):
        self.boxes, self.lost, self.fps, self.note = boxes, lost, fps, note  # boxes/lost from init


FPS_RE = re.compile(r"([0-9.]+)\s*tracked frames/s")


def run_tend(tend: Path, extra: list[str], seq: Seq, tmp: Path) -> Result:
    d = tmp / "frames"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for i, p in enumerate(seq.frames[seq.init:]):
        os.symlink(p.resolve(), d / f"{i:06d}{p.suffix.lower()}")
    out = tmp / "boxes.txt"
    b = seq.gt[seq.init]
    cmd = [str(tend), "track", "--frames", str(d), "--init",
           ",".join(f"{v:.2f}" for v in b), "--out", str(out)] + extra
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        die(f"tend failed on {seq.name} ({r.returncode}): {shlex.join(cmd)}\n{r.stderr[-2000:]}")
    m = FPS_RE.findall(r.stderr)
    fps = float(m[-1]) if m else float("nan")
    boxes, lost = [], []
    for line in out.read_text().split("\n"):
        if not line.strip():
            continue
        v = [float(x) for x in line.split(",")]
        is_lost = v[2] <= 0 or v[3] <= 0
        boxes.append(None if is_lost else v[:4])
        lost.append(is_lost)
    n = len(seq.frames) - seq.init
    if len(boxes) != n:
        die(f"tend wrote {len(boxes)} lines for {n} frames on {seq.name}: {shlex.join(cmd)}")
    return Result(boxes, lost, fps, "" if m else "no FPS on stderr")


def make_peer(name: str, nano_dir: Path):
    if name == "nano":
        p = cv2.TrackerNano_Params()
        p.backbone = str(nano_dir / "nanotrack_backbone_sim.onnx")
        p.neckhead = str(nano_dir / "nanotrack_head_sim.onnx")
        return cv2.TrackerNano_create(p)
    if name == "csrt":
        return cv2.TrackerCSRT_create()
    if name == "kcf":
        return cv2.TrackerKCF_create()
    die(f"unknown peer {name!r} (nano, csrt, kcf)")


def run_peer(name: str, nano_dir: Path, seq: Seq, images: list, max_size: float) -> Result:
    t = make_peer(name, nano_dir)
    b = seq.gt[seq.init]
    # CSRT and KCF search a padded window at full resolution: on a 640x540 machine box KCF takes
    # ~2 s a frame. Like the original KCF code (which halves the image when sqrt(w*h) >= 100),
    # they get frames scaled so that sqrt(w*h) of the init box is at most max_size; the resize
    # is timed as part of the update. NanoTrack crops and resizes to 255 itself.
    s = 1.0
    if name in ("csrt", "kcf") and max_size > 0:
        s = min(1.0, max_size / max(1.0, float(np.sqrt(b[2] * b[3]))))

    def prep(img):
        return img if s == 1.0 else cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)

    r0 = tuple(int(round(v * s)) for v in b)  # OpenCV wants an integer rect
    t.init(prep(images[0]), r0)
    boxes, lost, busy = [list(map(float, b))], [False], 0.0
    for img in images[1:]:
        t0 = time.perf_counter()
        ok, r = t.update(prep(img))
        busy += time.perf_counter() - t0
        ok = bool(ok) and r[2] > 0 and r[3] > 0
        boxes.append([float(v) / s for v in r] if ok else None)
        lost.append(not ok)
    return Result(boxes, lost, (len(images) - 1) / max(busy, 1e-9), f"scale {s:.3f}" if s != 1 else "")


def time_nano_threads(nano_dir: Path, images: list, init, threads: int) -> float:
    cv2.setNumThreads(threads)
    try:
        t = make_peer("nano", nano_dir)
        t.init(images[0], tuple(int(round(v)) for v in init))
        busy = 0.0
        for img in images[1:]:
            t0 = time.perf_counter()
            t.update(img)
            busy += time.perf_counter() - t0
        return (len(images) - 1) / max(busy, 1e-9)
    finally:
        cv2.setNumThreads(1)


# ----------------------------------------------------------------------------- metrics

def seq_metrics(seq: Seq, res: Result) -> dict:
    gt = seq.gt[seq.init:]
    vis = seq.vis[seq.init:]
    ious, errs = [], []
    per_iou = []
    for i in range(len(gt)):
        box = clip(res.boxes[i], seq.size)
        v = iou(box, gt[i]) if gt[i] is not None else None
        per_iou.append(v)
        if i == 0 or gt[i] is None:
            continue
        ious.append(v)
        errs.append(centre_err(box, gt[i]))
    ious_a, errs_a = np.array(ious), np.array(errs)
    succ = [float(np.mean(ious_a > t)) if len(ious_a) else float("nan") for t in THRESH_IOU]
    prec = [float(np.mean(errs_a <= t)) if len(errs_a) else float("nan") for t in THRESH_PX]

    # lost-and-found events
    gone = [g is None or v < GONE_VISIBLE for g, v in zip(gt, vis)]
    lost_ev, lost_ok, back_ev, back_ok = 0, 0, 0, 0
    events = []
    state = "present"  # present -> gone -> (back) present
    for i in range(1, len(gt)):
        if state == "present" and gone[i]:
            state = "gone"
            if i + LOST_WINDOW < len(gt):
                lost_ev += 1
                hit = any(res.lost[i:i + LOST_WINDOW + 1])
                lost_ok += hit
                events.append({"gone_at": i + seq.init, "reported_lost": hit})
        elif state == "gone" and gt[i] is not None and vis[i] >= BACK_VISIBLE:
            state = "present"
            if i + REFOUND_WINDOW < len(gt):
                back_ev += 1
                hit = any((per_iou[j] or 0) > REFOUND_IOU for j in range(i, i + REFOUND_WINDOW + 1))
                back_ok += hit
                events.append({"back_at": i + seq.init, "refound": hit})
    seen = [i for i in range(1, len(gt)) if gt[i] is not None and vis[i] >= BACK_VISIBLE]
    false_lost = sum(res.lost[i] for i in seen)
    return {
        "succ": succ, "prec": prec, "auc": float(np.mean(succ)), "p20": prec[20],
        "n_frames": len(ious), "lost_ev": lost_ev, "lost_ok": lost_ok, "back_ev": back_ev,
        "back_ok": back_ok, "false_lost": false_lost, "n_seen": len(seen), "fps": res.fps,
        "n_lost": int(sum(res.lost)),
        "events": events, "iou": per_iou, "mean_iou": float(np.mean(ious_a)) if len(ious_a) else 0.0,
    }


def group_metrics(ms: list[dict]) -> dict:
    succ = np.nanmean([m["succ"] for m in ms], axis=0)
    prec = np.nanmean([m["prec"] for m in ms], axis=0)
    fpss = [m["fps"] for m in ms if m["fps"] == m["fps"]]
    return {
        "succ": succ.tolist(), "prec": prec.tolist(), "auc": float(np.mean(succ)),
        "p20": float(prec[20]), "fps": float(np.median(fpss)) if fpss else float("nan"),
        "n_seq": len(ms), "n_frames": sum(m["n_frames"] for m in ms),
        "lost_ev": sum(m["lost_ev"] for m in ms), "lost_ok": sum(m["lost_ok"] for m in ms),
        "back_ev": sum(m["back_ev"] for m in ms), "back_ok": sum(m["back_ok"] for m in ms),
        "false_lost": sum(m["false_lost"] for m in ms), "n_seen": sum(m["n_seen"] for m in ms),
        "n_lost": sum(m["n_lost"] for m in ms),
    }


# ----------------------------------------------------------------------------- output

def plot(groups: dict, trackers: list[str], plots: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plots.mkdir(parents=True, exist_ok=True)
    written = []
    for g, per in groups.items():
        n_seq = next(iter(per.values()))["n_seq"]
        for kind in ("success", "precision"):
            fig, ax = plt.subplots(figsize=(5.5, 4.2), dpi=110)
            order = sorted(trackers, key=lambda t: -per[t]["auc" if kind == "success" else "p20"])
            for t in order:
                m = per[t]
                c = f"C{trackers.index(t) % 10}"  # one colour per tracker in every plot
                if kind == "success":
                    ax.plot(THRESH_IOU, m["succ"], label=f"{t} [{m['auc']:.3f}]", lw=2, color=c)
                else:
                    ax.plot(THRESH_PX, m["prec"], label=f"{t} [{m['p20']:.3f}]", lw=2, color=c)
            if kind == "success":
                ax.set(xlabel="Overlap threshold (IoU)", ylabel="Success rate", xlim=(0, 1),
                       ylim=(0, 1.02), title=f"Success plots of OPE - {g} ({n_seq} seq)")
                ax.legend(title="tracker [AUC]", loc="lower left", fontsize=8)
            else:
                ax.set(xlabel="Location error threshold (px)", ylabel="Precision", xlim=(0, 50),
                       ylim=(0, 1.02), title=f"Precision plots of OPE - {g} ({n_seq} seq)")
                ax.axvline(20, color="grey", lw=0.8, ls=":")
                ax.legend(title="tracker [prec@20px]", loc="lower right", fontsize=8)
            ax.grid(alpha=0.3)
            fig.tight_layout()
            p = plots / f"{kind}_{g}.png"
            fig.savefig(p)
            plt.close(fig)
            written.append(p)
    return written


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().split("\n"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def fmt_fps(v: float) -> str:
    return "n/a" if v != v else f"{v:.0f}"


def report(groups, trackers, per_seq, nano2, meta) -> str:
    L = ["# Tracker evaluation (OTB protocol)", ""]
    L += [f"- date: {meta['date']}",
          f"- machine: {meta['nproc']} CPUs ({meta['cpu']}); {meta['load']}",
          f"- command: `{meta['cmd']}`",
          f"- OpenCV {cv2.__version__}, peers with cv2.setNumThreads(1); CSRT/KCF on frames scaled "
          f"so that sqrt(w*h) of the init box <= {meta['max_size']:g} px (0 = off); "
          f"tend binary {meta['tend']}",
          f"- sequences: {meta['seqs']}",
          f"- wall time: {meta['wall']:.0f} s (of which {meta['render']:.0f} s loading and rendering "
          "recordings not yet cached)", ""]
    L += ["## Success AUC / precision @20 px / median fps", ""]
    hdr = "| tracker | " + " | ".join(f"{g} AUC | {g} P@20 | {g} fps" for g in groups) + " |"
    L += [hdr, "|" + "---|" * (1 + 3 * len(groups))]
    for t in trackers:
        cells = []
        for g, per in groups.items():
            m = per[t]
            cells += [f"{m['auc']:.3f}", f"{m['p20']:.3f}", fmt_fps(m["fps"])]
        L.append(f"| {t} | " + " | ".join(cells) + " |")
    L.append("")
    frames = ", ".join(f"{g}: {next(iter(p.values()))['n_seq']} seq / "
                       f"{next(iter(p.values()))['n_frames']} frames" for g, p in groups.items())
    L += [f"Frames scored (ground truth present, init frame excluded): {frames}."]
    if nano2:
        L += [f"NanoTrack speed on the bag with cv2.setNumThreads(2): {nano2[2]:.0f} fps "
              f"(1 thread in the same pass: {nano2[1]:.0f} fps; 2 cores shared with other jobs)."]
    L.append("")
    rendered = [g for g in groups if g != "bag"]
    if rendered:
        L += ["## Lost and found (rendered recordings)", "",
              f"Gone = bbox null or visible < {GONE_VISIBLE}; reported lost within {LOST_WINDOW} "
              f"frames; back = visible >= {BACK_VISIBLE}; re-found = IoU > {REFOUND_IOU} within "
              f"{REFOUND_WINDOW} frames; false lost = frames with visible >= {BACK_VISIBLE} "
              "reported lost.", "",
              "| tracker | " + " | ".join(f"{g} lost in 5 | {g} re-found in 10 | {g} false lost"
                                          for g in rendered) + " |",
              "|" + "---|" * (1 + 3 * len(rendered))]
        for t in trackers:
            cells = []
            for g in rendered:
                m = groups[g][t]
                cells += [f"{m['lost_ok']} of {m['lost_ev']}", f"{m['back_ok']} of {m['back_ev']}",
                          f"{m['false_lost']} of {m['n_seen']}"]
            L.append(f"| {t} | " + " | ".join(cells) + " |")
        never = [t for t in trackers if all(groups[g][t]["n_lost"] == 0 for g in groups)]
        if never:
            L += ["", f"Never reported lost on any frame: {', '.join(never)}."]
        L.append("")
    L += ["## Per sequence (AUC / P@20 / fps)", "",
          "| sequence | init frame | " + " | ".join(trackers) + " |",
          "|" + "---|" * (2 + len(trackers))]
    for name, (init, per) in per_seq.items():
        L.append(f"| {name} | {init} | " + " | ".join(
            f"{per[t]['auc']:.3f} / {per[t]['p20']:.2f} / {fmt_fps(per[t]['fps'])}" for t in trackers) + " |")
    L += ["", "Plots: " + ", ".join(f"`plots/{p.name}`" for p in meta["plots"]), ""]
    return "\n".join(L)


# ----------------------------------------------------------------------------- main

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tend", type=Path, default=REPO / "target/release/tend", help="tend binary")
    ap.add_argument("--label", action="append", default=[],
                    help="label of a tend variant (repeat; pairs with --tend-args by order)")
    ap.add_argument("--tend-args", action="append", default=[],
                    help='extra `tend track` arguments of a variant, e.g. "--tracker siamrpn"')
    ap.add_argument("--peers", default="nano,csrt,kcf", help="comma-separated: nano,csrt,kcf (or none)")
    ap.add_argument("--nanotrack", type=Path, default=REPO.parent / "shared/peers/nanotrack/v2")
    ap.add_argument("--bag", type=Path, default=REPO.parent / "shared/data/tracking/vot-bag")
    ap.add_argument("--seeds", default="1,2", help="render seeds (< 1000 only)")
    ap.add_argument("--presets", default="approach,distractors,lost-and-found,pan")
    ap.add_argument("--size", default="960x540")
    ap.add_argument("--seconds", type=float, default=12)
    ap.add_argument("--peer-max-size", type=float, default=128,
                    help="CSRT/KCF run on frames scaled so that sqrt(w*h) of the init box <= this "
                         "(0 = full resolution)")
    ap.add_argument("--no-bag", action="store_true")
    ap.add_argument("--no-nano-2t", action="store_true", help="skip the 2-thread Nano timing")
    ap.add_argument("--work", type=Path, default=Path("/tmp/tend-otb"),
                    help="recordings cache and raw per-frame results")
    ap.add_argument("--out", type=Path, default=BENCH / "otb_results.md")
    ap.add_argument("--plots", type=Path, default=BENCH / "plots")
    a = ap.parse_args()
    start = time.time()

    # --- checks
    if not a.tend.is_file() or not os.access(a.tend, os.X_OK):
        die(f"tend binary {a.tend}: missing or not executable (cargo build --release, or --tend PATH)")
    labels, extras = a.label or ["tend"], a.tend_args or [""]
    if len(extras) == 1 and len(labels) > 1:
        extras = extras * len(labels)
    if len(labels) != len(extras):
        die(f"{len(labels)} --label but {len(extras)} --tend-args: give one of each per variant")
    if len(set(labels)) != len(labels):
        die("--label values must differ")
    variants = [(lab, shlex.split(x)) for lab, x in zip(labels, extras)]
    peers = [p for p in a.peers.split(",") if p and p != "none"]
    for p in peers:
        if p not in ("nano", "csrt", "kcf"):
            die(f"unknown peer {p!r} (nano, csrt, kcf)")
    if "nano" in peers:
        for f in ("nanotrack_backbone_sim.onnx", "nanotrack_head_sim.onnx"):
            if not (a.nanotrack / f).is_file():
                die(f"NanoTrack model {a.nanotrack / f}: missing (--nanotrack DIR)")
        if not hasattr(cv2, "TrackerNano_Params"):
            die(f"OpenCV {cv2.__version__} has no TrackerNano")
    if ("csrt" in peers or "kcf" in peers) and not hasattr(cv2, "TrackerCSRT_create"):
        die("CSRT/KCF need opencv-contrib-python (not opencv-python)")
    seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
    if any(s >= 1000 for s in seeds):
        die("seeds >= 1000 are training data; evaluate on seeds below 1000")
    presets = [p for p in a.presets.split(",") if p.strip()]
    if not a.no_bag and not a.bag.is_dir():
        die(f"bag sequence {a.bag}: missing (--bag DIR or --no-bag)")
    for p in presets:
        if p not in ("approach", "pan", "lost-and-found", "distractors"):
            die(f"unknown preset {p!r}")
    cv2.setNumThreads(1)
    trackers = [lab for lab, _ in variants] + peers

    # A cargo build during the run would swap the binary under us: run a private copy.
    tmp = Path(tempfile.mkdtemp(prefix="otb_eval_"))
    atexit.register(shutil.rmtree, tmp, True)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so that atexit cleans up
    st = a.tend.stat()
    tend_desc = (f"{a.tend} (built {dt.datetime.fromtimestamp(st.st_mtime, dt.timezone.utc):%Y-%m-%d %H:%M} UTC, "
                 f"{st.st_size / 1e6:.0f} MB)")
    tend_bin = tmp / "tend"
    shutil.copy2(a.tend, tend_bin)

    # --- sequences
    t_render = time.time()
    seqs: list[Seq] = []
    if not a.no_bag:
        seqs.append(load_bag(a.bag))
    for s in seeds:
        for p in presets:
            rec = render(tend_bin, a.work, s, p, a.size, a.seconds)
            seqs += load_recording(rec, f"{p}-s{s}")
    if not seqs:
        die("no sequences")

    t_render = time.time() - t_render
    raw = a.work / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    # preflight: every tend variant on the first frames, so a bad --tend-args fails early
    pre = Seq("preflight", "pre", seqs[0].frames[seqs[0].init:seqs[0].init + 3], seqs[0].gt[seqs[0].init:seqs[0].init + 3],
              seqs[0].vis[seqs[0].init:seqs[0].init + 3], 0)
    for lab, extra in variants:
        run_tend(tend_bin, extra, pre, tmp)

    per_seq_metrics: dict[str, tuple[int, dict]] = {}
    by_group: dict[str, dict[str, list]] = {}
    nano2 = None
    cache_key, images = None, None
    for seq in seqs:
        t_seq = time.time()
        key = seq.frames[0].parent
        if key != cache_key:  # decode each recording once, for all its targets and peers
            images = None
            images = [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in seq.frames]
            if any(im is None for im in images):
                die(f"{seq.name}: unreadable frame")
            cache_key = key
        results = {}
        for lab, extra in variants:
            results[lab] = run_tend(tend_bin, extra, seq, tmp)
        for p in peers:
            results[p] = run_peer(p, a.nanotrack, seq, images[seq.init:], a.peer_max_size)
        ms = {t: seq_metrics(seq, r) for t, r in results.items()}
        per_seq_metrics[seq.name] = (seq.init, ms)
        for t, m in ms.items():
            by_group.setdefault(seq.group, {}).setdefault(t, []).append(m)
        (raw / f"{seq.name.replace('/', '_')}.json").write_text(json.dumps({
            "sequence": seq.name, "init": seq.init,
            "gt": seq.gt[seq.init:], "visible": seq.vis[seq.init:],
            "trackers": {t: {"boxes": r.boxes, "lost": r.lost, "fps": r.fps, "note": r.note, "iou": ms[t]["iou"],
                             "events": ms[t]["events"]} for t, r in results.items()},
        }))
        if seq.name == "bag" and "nano" in peers and not a.no_nano_2t:
            nano2 = {1: time_nano_threads(a.nanotrack, images[seq.init:], seq.gt[seq.init], 1),
                     2: time_nano_threads(a.nanotrack, images[seq.init:], seq.gt[seq.init], 2)}
        print(f"  {seq.name} (init {seq.init}, {len(seq.frames) - seq.init} frames, "
              f"{time.time() - t_seq:.0f} s): " +
              ", ".join(f"{t} {m['auc']:.3f}" for t, m in ms.items()), file=sys.stderr)
    shutil.rmtree(tmp, ignore_errors=True)

    groups = {g: {t: group_metrics(ms) for t, ms in per.items()}
              for g, per in sorted(by_group.items(), key=lambda kv: ["bag", "machine", "hmi"].index(kv[0]))}
    plots = plot(groups, trackers, a.plots)
    load = ""
    try:
        load = "load average " + " ".join(Path("/proc/loadavg").read_text().split()[:3]) + " at the end"
    except OSError:
        pass
    meta = {
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "nproc": os.cpu_count(), "cpu": cpu_model(), "load": load,
        "cmd": shlex.join([Path(sys.executable).as_posix(), *sys.argv]),
        "tend": tend_desc + " (" + ", ".join(
            f"{lab}: {shlex.join(x) or 'no extra args'}" for lab, x in variants) + ")",
        "seqs": (("bag (VOT, 198 frames); " if not a.no_bag else "") +
                 f"rendered seeds {a.seeds} x presets {a.presets}, {a.size}, {a.seconds:g} s at 30 fps, "
                 "targets machine + HMI"),
        "wall": time.time() - start, "plots": plots, "max_size": a.peer_max_size, "render": t_render,
    }
    md = report(groups, trackers, per_seq_metrics, nano2, meta)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(md)
    print(md)


if __name__ == "__main__":
    main()
