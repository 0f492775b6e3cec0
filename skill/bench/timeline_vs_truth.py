#!/usr/bin/env python3
"""Compares a `tend dry-run --json` timeline with a rendered recording's truth.json.

    tend dry-run REC/recording.avi --config CELL --json > run.json
    python3 skill/bench/timeline_vs_truth.py run.json REC/truth.json [--from SECONDS]

Prints each true state change (from --from on: the part of the recording where the screen is in
reading range) with the first reported event naming the new state while it holds, its latency,
and every reported machine state that the truth did not hold then or in the second before it
(invented). UNKNOWN and UNAVAILABLE are not machine states and are not counted either way.

The truth of a span is the state as its screen shows it (the span's `shown`): a seven-segment
panel says STOP for an optional stop, a program stop and a stop button alike and shows no block,
so there they are all STOPPED. Changes whose commanded state differs are listed with both; a
truth file from before `shown` existed is scored by its `execution`. Standard library only.
"""
import json
import sys

UNSURE = {"UNKNOWN", "UNAVAILABLE"}


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    start = 0.0
    if "--from" in sys.argv:
        start = float(sys.argv[sys.argv.index("--from") + 1])
        args = [a for a in args if a != sys.argv[sys.argv.index("--from") + 1]]
    if len(args) != 2:
        sys.exit(__doc__)
    run = json.loads(open(args[0]).read().strip().splitlines()[-1])
    spans = json.load(open(args[1]))["spans"]
    for s in spans:
        s["commanded"] = s["execution"]
        s["execution"] = s.get("shown", s["execution"])
    events = [e for e in run["timeline"] if e["execution"] not in UNSURE]
    found = within = 0
    changes = [s for s in spans[1:] if s["start"] >= start]
    print("| truth change | at | reported at | latency |")
    print("|---|---|---|---|")
    for s in changes:
        hit = next(
            (e for e in events if e["execution"] == s["execution"] and s["start"] <= e["time"] < s["end"]),
            None,
        )
        name = s["execution"] if s["execution"] == s["commanded"] else f"{s['execution']} (commanded {s['commanded']})"
        if hit is None:
            print(f"| {name} | {s['start']:.1f} s | missed | |")
            continue
        lat = hit["time"] - s["start"]
        found += 1
        within += lat <= 1.0
        print(f"| {name} | {s['start']:.1f} s | {hit['time']:.2f} s | {lat:.2f} s |")
    invented = [
        e for e in events
        if not any(x["execution"] == e["execution"] and x["start"] <= e["time"] and x["end"] > e["time"] - 1.0 for x in spans)
    ]
    for e in invented:
        print(f"invented: {e['execution']} at {e['time']:.2f} s from {e['evidence'][:2]}")
    print(
        f"{found} of {len(changes)} changes found, {within} within 1 s, {len(invented)} invented; "
        f"{run['frames']} frames, {run['speed']:.2f}x real time"
    )


if __name__ == "__main__":
    main()
