#!/usr/bin/env python3
"""Two tend builds' tracking speed, alternating sequence by sequence in one run.

A speed change is judged against the build before it on the same machine in the same minutes:
this machine's speed drifts by up to 2x within an hour, so figures from different runs do not
compare. For every rendered recording of the chosen seeds (machine and HMI targets, the
sequences and init frames of otb_eval.py) each build tracks the sequence in turn, `--rounds`
times, and the script prints each build's median fps per target kind, the ratio, and whether
the two builds wrote the same boxes (a speed change that keeps the arithmetic should).

    python3 ab_speed.py --new target/release/tend --old /tmp/tend-old \
        --tend-args '--tracker siamrpn --model siamese-tracker/models/distilled' --seeds 5,6

Recordings are rendered with `tend sim record` into --work on first use (as otb_eval.py does).
"""
import argparse
import shlex
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import otb_eval  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--new", type=Path, required=True, help="the tend build under test")
    ap.add_argument("--old", type=Path, required=True, help="the tend build it is compared with")
    ap.add_argument("--tend-args", default="", help="extra `tend track` arguments for both builds")
    ap.add_argument("--seeds", default="5,6", help="rendering seeds (dev seeds by default)")
    ap.add_argument("--presets", default="approach,distractors,lost-and-found,pan")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/tend-otb-dev"))
    a = ap.parse_args()
    for b in (a.new, a.old):
        if not b.is_file():
            otb_eval.die(f"{b}: no such tend binary (build it with `cargo build --release -p skill`)")
    extra = shlex.split(a.tend_args)
    seqs = []
    for seed in [int(s) for s in a.seeds.split(",") if s]:
        for preset in [p for p in a.presets.split(",") if p]:
            rec = otb_eval.render(a.new, a.work, seed, preset, "960x540", 12.0)
            seqs += otb_eval.load_recording(rec, f"{preset}-s{seed}")
    fps = {"new": {}, "old": {}}
    same = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for r in range(a.rounds):
            for seq in seqs:
                # Alternate which build goes first, so neither always runs on a warm cache.
                order = [("new", a.new), ("old", a.old)] if r % 2 == 0 else [("old", a.old), ("new", a.new)]
                boxes = {}
                for name, binary in order:
                    res = otb_eval.run_tend(binary, extra, seq, tmp)
                    fps[name].setdefault(seq.name, []).append(res.fps)
                    boxes[name] = res.boxes
                same[seq.name] = same.get(seq.name, True) and boxes["new"] == boxes["old"]
                print(f"  round {r + 1} {seq.name}: new {fps['new'][seq.name][-1]:.1f} "
                      f"old {fps['old'][seq.name][-1]:.1f} fps", file=sys.stderr)
    print(f"tend track {a.tend_args}; new {a.new}, old {a.old}; seeds {a.seeds}; {a.rounds} rounds")
    print("| sequence | new fps | old fps | new/old | same boxes |")
    print("|---|---|---|---|---|")
    for seq in seqs:
        n = statistics.median(fps["new"][seq.name])
        o = statistics.median(fps["old"][seq.name])
        print(f"| {seq.name} | {n:.1f} | {o:.1f} | {n / o:.2f} | {'yes' if same[seq.name] else 'NO'} |")
    for group in ("machine", "hmi"):
        names = [s.name for s in seqs if s.group == group]
        if not names:
            continue
        n = statistics.median(statistics.median(fps["new"][k]) for k in names)
        o = statistics.median(statistics.median(fps["old"][k]) for k in names)
        ratios = [statistics.median(fps["new"][k]) / statistics.median(fps["old"][k]) for k in names]
        print(f"{group}: median fps new {n:.1f}, old {o:.1f}; median per-sequence ratio "
              f"{statistics.median(ratios):.2f}; same boxes on {sum(same[k] for k in names)} of {len(names)}")


if __name__ == "__main__":
    main()
