#!/usr/bin/env python3
"""How well the screen was tracked in a dry run of a rendered recording.

    tend dry-run REC/recording.avi --config REC/cell/cell.toml --tracks tracks.jsonl
    python3 skill/bench/tracks_vs_truth.py tracks.jsonl REC/truth.json [--from 19] [--list]

Counts the frames (from `--from` seconds) whose target screen is in view (95 % of it or more,
by the truth) and whose screen box is missing or overlaps the truth's box by an IoU under 0.5,
and how many frames were read although their box was on something else (IoU 0.3 or less with the
part of the screen in view, or no screen in view).
`--list` prints every counted frame.
"""
import argparse
import json
import sys


def iou(a, b):
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("tracks")
    ap.add_argument("truth")
    ap.add_argument("--from", dest="start", type=float, default=0.0)
    ap.add_argument("--list", action="store_true")
    a = ap.parse_args()
    try:
        truth = json.load(open(a.truth))
        target = truth["manifest"]["target"]
        screens, seen = {}, {}
        for f in truth["frames"]:
            s = f["machines"][target]["hmi"]
            seen[f["index"]] = s["bbox"] if s.get("bbox") and s.get("visible", 0) > 0 else None
            screens[f["index"]] = seen[f["index"]] if s.get("visible", 0) >= 0.95 else None
    except (OSError, ValueError, KeyError, IndexError, TypeError) as e:
        sys.exit(f"{a.truth}: not a cell-sim truth file ({e}); give the recording's truth.json")
    in_view = lost = wrong_read = 0
    with open(a.tracks) as fh:
        for n, line in enumerate(fh, 1):
            try:
                t = json.loads(line)
                frame, time = t["frame"], t["time"]
            except (ValueError, KeyError, TypeError) as e:
                sys.exit(f"{a.tracks}:{n}: not a --tracks line ({e}); write it with tend dry-run --tracks")
            if time < a.start:
                continue
            box = t["hmi"]["rect"] if t.get("hmi") else None
            s, part = screens.get(frame), seen.get(frame)
            if box is not None and t.get("not_read") is None and (part is None or iou(box, part) <= 0.3):
                wrong_read += 1
            if s is None:
                continue
            in_view += 1
            if box is None or iou(box, s) < 0.5:
                lost += 1
                if a.list:
                    print(f"{time:.3f} s frame {frame}: box {box}, truth {[round(v) for v in s]}, {t.get('not_read')}")
    print(f"{in_view} frames with the screen in view, {lost} of them with no box or IoU < 0.5; "
          f"{wrong_read} frames read from a box on something else")


if __name__ == "__main__":
    main()
