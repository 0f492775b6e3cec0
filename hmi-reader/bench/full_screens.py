"""Accuracy of whole-screen reads: segmentation and recognition together.

    python3 hmi-reader/bench/full_screens.py [--tend target/release/tend] [--work /tmp/tend-screens]

Each truth line is matched to the line `tend read-hmi --json` read whose box overlaps it most
(IoU of the boxes, at least 0.2); found = such a line exists, exact = its text equals the truth
(runs of spaces collapsed), CER over all truth characters (a truth line with no match counts
all its characters wrong). Two sets:
  * the 11 LinuxCNC screenshots in ../shared/data/hmi/linuxcnc-screens with the hand labels of
    hmi-reader/bench/real_labels.json (skipped when ../shared is absent). The labels were cut
    for the line benchmark, 24 per image, so lines the reader joins or splits differently
    count as not found: compare builds, not engines;
  * 12 rendered 1280x800 screens (`tend synth-screen`, 4 styles x seeds 101-103) with their
    truth files.
"""
import argparse
import json
import os
import subprocess

from ocr_bench import lev, norm

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))


def iou(a, b):
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    iw = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    ih = max(0, min(ay + ah, by + bh) - max(ay, by))
    inter = iw * ih
    union = aw * ah + bw * bh - inter
    return inter / union if union > 0 else 0.0


def score(tend, img, truth):
    out = subprocess.run([tend, "read-hmi", "--json", img], capture_output=True, text=True, check=True).stdout
    r = json.loads(out.splitlines()[0])
    lines = r["lines"]
    found = exact = errors = chars = 0
    for t in truth:
        tt = norm(t["text"])
        chars += len(tt)
        best = max(lines, key=lambda l: iou(l["bbox"], t["bbox"]), default=None)
        if best is None or iou(best["bbox"], t["bbox"]) < 0.2:
            errors += len(tt)
            continue
        found += 1
        p = norm(best["text"])
        exact += p == tt
        errors += lev(p, tt)
    return len(truth), found, exact, errors, chars, r["elapsed_ms"], len(lines)


def report(name, tend, items):
    n = f = e = er = c = nl = 0
    ms = []
    for img, truth in items:
        a = score(tend, img, truth)
        n, f, e, er, c, nl = n + a[0], f + a[1], e + a[2], er + a[3], c + a[4], nl + a[6]
        ms.append(a[5])
    ms.sort()
    print(f"| {name} | {len(items)} | {n} | {f / n:.1%} | {e / n:.1%} | {er / c:.2%} | {nl} | {ms[len(ms) // 2]:.0f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tend", default=os.path.join(ROOT, "target", "release", "tend"))
    ap.add_argument("--work", default="/tmp/tend-screens")
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    print("| set | screens | truth lines | found | exact | CER | lines read | ms per screen (median) |")
    print("|---|---|---|---|---|---|---|---|")
    screens = os.path.join(SHARED, "data", "hmi", "linuxcnc-screens")
    if os.path.isdir(screens):
        labels = json.load(open(os.path.join(HERE, "real_labels.json")))
        report("LinuxCNC screenshots", args.tend,
               [(os.path.join(screens, e["image"]), e["lines"]) for e in labels["images"]])
    items = []
    for style in ("fanuc", "axis", "haas", "segment"):
        for seed in (101, 102, 103):
            p = os.path.join(args.work, f"{style}_{seed}.png")
            t = p + ".json"
            if not os.path.exists(t):
                subprocess.run([args.tend, "synth-screen", "--style", style, "--seed", str(seed), "--out", p,
                                "--truth", t], check=True)
            truth = json.load(open(t))
            items.append((p, truth["lines"] if isinstance(truth, dict) else truth))
    report("rendered 1280x800 screens", args.tend, items)


if __name__ == "__main__":
    main()
