"""The right machine among look-alikes: global search (`tend locate`) for the tended machine's
set-up template in rendered frames that show it beside at least two machines of the same livery
and brand (differing only in size, model name and screen style).

    python3 siamese-tracker/bench/look_alikes.py [--tend target/release/tend] [--seeds 5000-5039]

For each seed: `tend sim record --preset approach --look-alikes --machines 5` (864x486, 6 s at
4 fps, the camera approaching the row); the template is the target's true box in frame 0, as
`tend setup --frame` would cut it at the start of the recording. Queries: every later frame in
which the target and at least two other machines are each at least 90 % visible. A query is
right when the box found overlaps the target's true box with IoU >= 0.5, and it names a wrong
machine when its box overlaps another machine's more. A scene is right when all its queries are.
Two searches in the same run: the template alone (`tend locate --template`), and the template
with the look-alikes that `tend locate --setup FRAME --box BOX` finds in frame 0 by itself
(places at least 0.5 alike, not overlapping the target), which a re-detection must not prefer.
"""
import argparse
import json
import os
import subprocess

from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))


def iou(a, b):
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    iw = max(0.0, min(ax + aw, bx + bw) - max(ax, bx))
    ih = max(0.0, min(ay + ah, by + bh) - max(ay, by))
    inter = iw * ih
    union = aw * ah + bw * bh - inter
    return inter / union if union > 0 else 0.0


def seeds_of(spec):
    if "-" in spec:
        a, b = spec.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in spec.split(",")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tend", default=os.path.join(ROOT, "target", "release", "tend"))
    ap.add_argument("--seeds", default="5000-5039")
    ap.add_argument("--machines", type=int, default=5)
    ap.add_argument("--work", default="/tmp/tend-look-alikes")
    args = ap.parse_args()
    stats = {}
    for seed in seeds_of(args.seeds):
        out = os.path.join(args.work, f"seed{seed}")
        if not os.path.exists(os.path.join(out, "truth.json")):
            subprocess.run([args.tend, "sim", "record", "--seed", str(seed), "--out", out, "--preset", "approach",
                            "--look-alikes", "--machines", str(args.machines), "--size", "864x486", "--seconds", "6",
                            "--fps", "4", "--format", "frames"], check=True, capture_output=True)
        truth = json.load(open(os.path.join(out, "truth.json")))
        frames = truth["frames"]
        target = next(m for m in frames[0]["machines"] if m["target"])
        if not target["machine"]["bbox"] or target["machine"]["visible"] < 0.9:
            print(f"seed {seed}: the target is not in full view at the start; skipped")
            continue
        x, y, w, h = (round(v) for v in target["machine"]["bbox"])
        tpl = os.path.join(out, "template.png")
        Image.open(os.path.join(out, "frames", "000000.jpg")).crop((x, y, x + w, y + h)).save(tpl)
        for m in ("template only (--template)", "template and its look-alikes (--setup --box)"):
            stats.setdefault(m, {"scenes": 0, "scenes_right": 0, "queries": 0, "right": 0, "look_alike": 0})
        frame0 = os.path.join(out, "frames", "000000.jpg")
        modes = [("template only (--template)", ["--template", tpl]),
                 ("template and its look-alikes (--setup --box)", ["--setup", frame0, "--box", f"{x},{y},{w},{h}"])]
        wrong = {m: False for m, _ in modes}
        n = 0
        for f in frames[1:]:
            ms = [m for m in f["machines"] if m["machine"]["bbox"] and m["machine"]["visible"] >= 0.9]
            t = next((m for m in ms if m["target"]), None)
            if t is None or len(ms) < 3:
                continue
            img = os.path.join(out, "frames", f"{f['index']:06}.jpg")
            n += 1
            for mode, setup in modes:
                r = subprocess.run([args.tend, "locate", "--json"] + setup + [img], capture_output=True, text=True,
                                   check=True)
                box = json.loads(r.stdout).get("box")
                st = stats[mode]
                st["queries"] += 1
                best = max(ms, key=lambda m: iou(box, m["machine"]["bbox"])) if box else None
                if box and iou(box, t["machine"]["bbox"]) >= 0.5:
                    st["right"] += 1
                else:
                    wrong[mode] = True
                    if best is not None and not best["target"] and \
                            iou(box, best["machine"]["bbox"]) > iou(box, t["machine"]["bbox"]):
                        st["look_alike"] += 1
        if n == 0:
            print(f"seed {seed}: no frame shows the target beside two others; skipped")
            continue
        for mode, _ in modes:
            stats[mode]["scenes"] += 1
            stats[mode]["scenes_right"] += not wrong[mode]
        print(f"seed {seed}: {n} queries; " + ", ".join(f"{m}: {'WRONG' if wrong[m] else 'right'}" for m, _ in modes))
    print()
    print("| search | scenes right | queries right | a look-alike chosen |")
    print("|---|---|---|---|")
    for mode, st in stats.items():
        print(f"| {mode} | {st['scenes_right']} of {st['scenes']} ({st['scenes_right'] / max(st['scenes'], 1):.1%}) | "
              f"{st['right']} of {st['queries']} ({st['right'] / max(st['queries'], 1):.1%}) | {st['look_alike']} |")


if __name__ == "__main__":
    main()
