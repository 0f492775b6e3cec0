#!/usr/bin/env bash
# Service load while a dry run is processing (issue 7's target: >= 5000 GET /status per second on
# loopback, p99 <= 10 ms, no errors). Writes a cell config for the bundled demo cell over the
# bundled recording (864x486, 8 fps, 40 s) paced at real time, starts `tend serve` on 127.0.0.1
# (a free port), checks that /status answers 200 with JSON, and runs wrk against /status for
# ${TEND_LOAD_SECONDS:-20} s from the recording's ${TEND_LOAD_FROM:-18} s on: the screen is in reading
# range from about 19 s, so the pipeline tracks every frame and reads the screen through the
# window, which ends before the recording does (/metrics before and after show by how much).
#
# Two loads, three runs each, every run on a fresh server:
#   saturation: wrk -t2 -c32, as fast as wrk goes (throughput, and latency at that throughput);
#   at rate:    wrk -t2 -c40 with each connection waiting 40000 / ${TEND_LOAD_RATE:-8000} ms after every
#               answer (whole ms), so that the rate stays a little above the target's 5000 req/s
#               (about 5500 arrive: latency at the target's rate; wrk, unlike wrk2, does not
#               correct for coordinated omission).
# Prints each run, the medians, and PASS or FAIL against the target for each load; exits 0 only
# when both pass. Needs wrk (Debian: apt-get install -y wrk), curl and python3.
# Knobs: TEND_LOAD_SECONDS (20), TEND_LOAD_FROM (18; FROM + SECONDS at most 39), TEND_LOAD_RATE
# (8000), TEND_LOAD_KEEP (a folder to keep wrk's output and the /metrics scrapes in).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
SECS=${TEND_LOAD_SECONDS:-20}
FROM=${TEND_LOAD_FROM:-18}
RATE=${TEND_LOAD_RATE:-8000}
if [ $((FROM + SECS)) -gt 39 ]; then
    echo "TEND_LOAD_FROM=$FROM + TEND_LOAD_SECONDS=$SECS: keep the sum at most 39 (the recording is 40 s and must outlast the load)" >&2
    exit 2
fi
for tool in wrk curl python3; do
    if ! command -v "$tool" >/dev/null; then
        echo "$tool is missing: apt-get install -y $tool (Debian package \`$tool\`)" >&2
        exit 2
    fi
done
cargo build --release -q -p skill
TEND=$ROOT/target/release/tend

# Under target/ (this checkout's own) rather than /tmp, which other work on the machine shares.
mkdir -p target
DIR=$(mktemp -d "$ROOT/target/status-load.XXXXXX")
PID=
cleanup() {
    if [ -n "$PID" ]; then
        kill "$PID" 2>/dev/null || true
        wait "$PID" 2>/dev/null || true
    fi
    rm -rf "$DIR"
}
trap cleanup EXIT

cp examples/cells/demo/machine.png examples/cells/demo/hmi.png "$DIR/"
cat >"$DIR/cell.toml" <<EOF
[cell]
name = "demo"
[source]
path = "$ROOT/examples/recordings/demo/recording.avi"
pace = true
[templates]
machine = "machine.png"
hmi = "hmi.png"
[reader]
controller = "haas"
EOF

# wrk's summary as one JSON line (latencies in microseconds); errors.status counts answers >= 400.
REPORT='done = function(summary, latency, requests)
    local e = summary.errors
    io.write(string.format(
        "WRK {\"requests\":%d,\"duration_us\":%d,\"p50_us\":%d,\"p99_us\":%d,\"max_us\":%d," ..
        "\"connect\":%d,\"read\":%d,\"write\":%d,\"status\":%d,\"timeout\":%d}\n",
        summary.requests, summary.duration, latency:percentile(50), latency:percentile(99),
        latency.max, e.connect, e.read, e.write, e.status, e.timeout))
end'
echo "$REPORT" >"$DIR/saturation.lua"
# wrk's delay() is whole milliseconds per connection after each answer.
RATE_CONNS=40
DELAY_MS=$((RATE_CONNS * 1000 / RATE))
printf 'function delay() return %d end\n%s\n' "$DELAY_MS" "$REPORT" >"$DIR/rate.lua"

# One run: a fresh server, wrk for SECS from the recording's FROM s; appends a JSON line to
# $DIR/$mode.jsonl and prints the run.
run_once() {
    local mode=$1 i=$2 conns=$3
    local out=$DIR/serve-$mode$i.out
    "$TEND" serve --config "$DIR/cell.toml" --listen 127.0.0.1:0 >"$out" 2>"$DIR/serve-$mode$i.err" &
    PID=$!
    local addr= t=0
    while [ -z "$addr" ]; do
        addr=$(sed -n 's|^listening on http://||p' "$out")
        if ! kill -0 "$PID" 2>/dev/null; then
            echo "tend serve exited before listening:" >&2
            cat "$DIR/serve-$mode$i.err" >&2
            exit 1
        fi
        t=$((t + 1))
        if [ "$t" -gt 600 ]; then
            echo "tend serve did not print 'listening on' within 60 s" >&2
            exit 1
        fi
        sleep 0.1
    done
    local url=http://$addr code ts
    # /status answers 200 with the snapshot's JSON; wait for the recording's FROM s.
    t=0
    while :; do
        code=$(curl -s -o "$DIR/status.json" -w '%{http_code}' "$url/status" || true)
        if [ "$code" != 200 ] || ! ts=$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); assert "state" in d and "counters" in d; print((d["frame"] or {}).get("timestamp", -1))' "$DIR/status.json" 2>/dev/null); then
            echo "GET /status answered ${code:-nothing}, not 200 with the snapshot's JSON:" >&2
            head -c 500 "$DIR/status.json" >&2
            exit 1
        fi
        python3 -c 'import sys; sys.exit(float(sys.argv[1]) < float(sys.argv[2]))' "$ts" "$FROM" && break
        t=$((t + 1))
        if [ "$t" -gt 600 ]; then
            echo "the pipeline did not reach the recording's $FROM s within 60 s (last frame at $ts s)" >&2
            exit 1
        fi
        sleep 0.1
    done
    local tag=$mode$i
    curl -sf "$url/metrics" >"$DIR/before-$tag.prom"
    wrk -t2 -c"$conns" -d"${SECS}s" --latency -s "$DIR/$mode.lua" "$url/status" >"$DIR/wrk-$tag.txt"
    curl -sf "$url/metrics" >"$DIR/after-$tag.prom"
    kill "$PID"
    wait "$PID" 2>/dev/null || true
    PID=
    python3 - "$DIR" "$tag" "$i" >>"$DIR/$mode.jsonl" <<'EOF'
import json, sys
d, tag, i = sys.argv[1:]
w = json.loads(next(l for l in open(f"{d}/wrk-{tag}.txt") if l.startswith("WRK "))[4:])
def counters(f):
    out = {}
    for l in open(f):
        if l.startswith("tend_") and " " in l:
            k, v = l.rsplit(" ", 1)
            out[k] = float(v)
    return out
b, a = counters(f"{d}/before-{tag}.prom"), counters(f"{d}/after-{tag}.prom")
secs = w["duration_us"] / 1e6
up = lambda k: a.get(k, 0) - b.get(k, 0)
print(json.dumps({
    "run": int(i), "rps": w["requests"] / secs, "p50_ms": w["p50_us"] / 1e3,
    "p99_ms": w["p99_us"] / 1e3, "max_ms": w["max_us"] / 1e3,
    "errors": sum(w[k] for k in ("connect", "read", "write", "status", "timeout")),
    "socket": {k: w[k] for k in ("connect", "read", "write", "timeout")}, "bad_status": w["status"],
    "frames_per_s": up("tend_frames_total") / secs, "tracked": up("tend_tracked_frames_total"),
    "read": up("tend_read_frames_total"), "dropped": up("tend_dropped_frames_total"), "secs": secs,
}))
EOF
    python3 - "$DIR/$mode.jsonl" <<'EOF'
import json, sys
r = json.loads(open(sys.argv[1]).read().splitlines()[-1])
print(f"  run {r['run']}: {r['rps']:.0f} req/s, p50 {r['p50_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms, "
      f"max {r['max_ms']:.1f} ms, errors {r['errors']} (status >= 400: {r['bad_status']}, socket {r['socket']}); "
      f"pipeline in the window: {r['frames_per_s']:.1f} frames/s taken, {r['tracked'] / r['secs']:.1f} tracked/s, "
      f"{r['read'] / r['secs']:.2f} read/s ({r['tracked']:.0f} tracked, {r['read']:.0f} read, "
      f"{r['dropped']:.0f} not read because the reader was busy)")
EOF
    if [ -n "${TEND_LOAD_KEEP:-}" ]; then
        mkdir -p "$TEND_LOAD_KEEP"
        cp "$DIR/wrk-$tag.txt" "$DIR/before-$tag.prom" "$DIR/after-$tag.prom" "$TEND_LOAD_KEEP/"
    fi
}

# Medians of one load and its verdict; "PASS" or "FAIL" on the last line.
verdict() {
    python3 - "$DIR/$1.jsonl" "$2" <<'EOF'
import json, statistics, sys
runs = [json.loads(l) for l in open(sys.argv[1])]
med = lambda k: statistics.median(r[k] for r in runs)
rps, p50, p99 = med("rps"), med("p50_ms"), med("p99_ms")
errors = sum(r["errors"] for r in runs)
working = all(r["tracked"] > 0 and r["read"] > 0 for r in runs)
ok = rps >= 5000 and p99 <= 10 and errors == 0 and working
print(f"  median: {rps:.0f} req/s, p50 {p50:.2f} ms, p99 {p99:.2f} ms; errors in the three runs: {errors}; "
      f"pipeline {statistics.median(r['tracked'] / r['secs'] for r in runs):.1f} tracked/s, "
      f"{statistics.median(r['read'] / r['secs'] for r in runs):.2f} read/s")
if not working:
    print("  the pipeline did not track and read in every window: this was not a load during a dry run")
print(f"{sys.argv[2]}: " + ("PASS" if ok else "FAIL") +
      f" (target >= 5000 req/s, p99 <= 10 ms, 0 errors): {rps:.0f} req/s, p99 {p99:.2f} ms, {errors} errors")
EOF
}

echo "$(wrk --version 2>&1 | head -1 | cut -d' ' -f1-2); ${SECS} s windows from the recording's $FROM s; load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo "saturation: wrk -t2 -c32 -d${SECS}s --latency http://ADDR/status"
for i in 1 2 3; do run_once saturation "$i" 32; done
sat=$(verdict saturation "saturation")
echo "$sat"
echo "at rate: wrk -t2 -c$RATE_CONNS -d${SECS}s --latency, ${DELAY_MS} ms after each answer per connection (offered at most $((RATE_CONNS * 1000 / DELAY_MS)) req/s)"
for i in 1 2 3; do run_once rate "$i" "$RATE_CONNS"; done
rate=$(verdict rate "at rate")
echo "$rate"
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "summary: $(tail -1 <<<"$sat"); $(tail -1 <<<"$rate")"
if tail -1 <<<"$sat" | grep -q PASS && tail -1 <<<"$rate" | grep -q PASS; then exit 0; fi
exit 1
