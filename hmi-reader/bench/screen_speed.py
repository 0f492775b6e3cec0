"""Speed of whole-screen reads, cold and warm, against another build in the same run.

    python3 hmi-reader/bench/screen_speed.py [--tend target/release/tend] [--baseline OTHER_TEND]
                                             [--passes 3] [--rounds 3] [--one-shot]

Two sets: 12 rendered 1280x800 screens (`tend synth-screen`, 4 styles x seeds 1-3, as in
ocr_bench.py) and the 11 LinuxCNC screenshots in ../shared/data/hmi/linuxcnc-screens (skipped
when ../shared is absent). One `tend read-hmi --json` process reads the set `--passes` times
over (copies under distinct names); the first pass is a fresh process's (cold: the reader builds
its fixed-width plans while it reads), the last is what a long-running reader sees (warm). Each
build runs `--rounds` times, alternating with the baseline; the figures are medians of the
per-screen `elapsed_ms` over all rounds. Lines whose text differs between the builds are counted.
With --one-shot, each screen is instead read by a process of its own (`tend read-hmi IMAGE`, as a
user checks one screen), the builds alternating, `--rounds` times over the set.
"""
import argparse
import os
import shutil
import statistics
import subprocess
import tempfile

from ocr_bench import run_tend

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))


def run(tend, sets):
    """sets: list of lists of files (one list per pass) -> ([ms per pass], {file: [texts]})."""
    _, ms, _, recs = run_tend(tend, [f for s in sets for f in s], single_line=False)
    by = {r["image"]: r for r in recs}
    it = iter(ms)
    per_pass = [[next(it) for _ in s] for s in sets]
    texts = {os.path.basename(f): [l["text"] for l in by[f]["lines"]] for f in sets[-1]}
    return per_pass, texts


def one_shot(name, tend, baseline, images, rounds):
    builds = {"tend": tend} | ({"baseline": baseline} if baseline else {})
    ms = {b: [] for b in builds}
    for r in range(rounds):
        order = list(builds.items()) if r % 2 == 0 else list(reversed(builds.items()))
        for img in images:
            for b, exe in order:
                m, _ = run(exe, [[img]])
                ms[b] += m[0]
    print(f"\n{name}: {len(images)} screens, one process per read, {rounds} rounds")
    for b in builds:
        print(f"| {b} | {statistics.median(ms[b]):.1f} ms median over {len(ms[b])} reads |")
    if baseline:
        r = statistics.median(ms["baseline"]) / statistics.median(ms["tend"])
        print(f"one-shot: tend is {r:.2f}x the baseline's speed")


def bench(name, tend, baseline, images, passes, rounds, tmp):
    sets = []
    for p in range(passes):
        d = os.path.join(tmp, name.replace(" ", "_"), f"pass{p}")
        os.makedirs(d, exist_ok=True)
        sets.append([shutil.copy(i, os.path.join(d, os.path.basename(i))) for i in images])
    builds = {"tend": tend} | ({"baseline": baseline} if baseline else {})
    ms = {b: [[] for _ in range(passes)] for b in builds}
    texts = {}
    for _ in range(rounds):
        for b, exe in builds.items():
            m, texts[b] = run(exe, sets)
            for p in range(passes):
                ms[b][p] += m[p]
    print(f"\n{name}: {len(images)} screens, {passes} passes in one process, {rounds} rounds")
    print("| build | first pass (cold), median ms | last pass (warm), median ms | max warm ms |")
    print("|---|---|---|---|")
    for b in builds:
        print(f"| {b} | {statistics.median(ms[b][0]):.1f} | {statistics.median(ms[b][-1]):.1f} | {max(ms[b][-1]):.1f} |")
    if baseline:
        for p, label in ((0, "cold"), (passes - 1, "warm")):
            r = statistics.median(ms["baseline"][p]) / statistics.median(ms["tend"][p])
            print(f"{label}: tend is {r:.2f}x the baseline's speed")
        a, b = texts["tend"], texts["baseline"]
        diff = sum(x != y for k in a for x, y in zip(a[k], b.get(k, [])))
        count = sum(len(v) for v in a.values())
        lens = sum(len(a[k]) != len(b.get(k, [])) for k in a)
        print(f"lines read differently from the baseline: {diff} of {count} ({lens} screens with another line count)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tend", default=os.path.join(ROOT, "target", "release", "tend"))
    ap.add_argument("--baseline")
    ap.add_argument("--passes", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--one-shot", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rendered = []
        for style in ("fanuc", "axis", "haas", "segment"):
            for seed in (1, 2, 3):
                p = os.path.join(tmp, f"screen_{style}_{seed}.png")
                subprocess.run([args.tend, "synth-screen", "--style", style, "--seed", str(seed), "--out", p],
                               check=True, capture_output=True)
                rendered.append(p)
        if args.one_shot:
            one_shot("rendered 1280x800 screens", args.tend, args.baseline, rendered, args.rounds)
        else:
            bench("rendered 1280x800 screens", args.tend, args.baseline, rendered, args.passes, args.rounds, tmp)
        shots_dir = os.path.join(SHARED, "data", "hmi", "linuxcnc-screens")
        if os.path.isdir(shots_dir):
            shots = sorted(os.path.join(shots_dir, f) for f in os.listdir(shots_dir) if f.endswith(".png"))
            if args.one_shot:
                one_shot("LinuxCNC screenshots", args.tend, args.baseline, shots, args.rounds)
            else:
                bench("LinuxCNC screenshots", args.tend, args.baseline, shots, args.passes, args.rounds, tmp)


if __name__ == "__main__":
    main()
