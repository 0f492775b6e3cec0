#!/usr/bin/env bash
# Dry-run speed and peak memory on a 1080p30 recording (issue 7's target: >= 2x real time,
# <= 400 MB). Renders the recording once (tend sim record: the demo scene at 1920x1080, 30 fps,
# 40 s, H.264 through ffmpeg) into ${TEND_BENCH_DIR:-/tmp/tend-bench-1080}, then runs the dry run
# of the bundled demo cell over it three times under /usr/bin/time (--latest: reading as often
# as the pipeline allows) and prints each run's speed and peak resident memory, and the median.
# Faster than real time the reader sees fewer frames per second of video than live, so the
# timeline is then checked on one more run at the recording's own pace (--realtime), which is
# what the cell would have reported live. Needs ffmpeg and GNU time (Debian `time`).
set -euo pipefail
cd "$(dirname "$0")/../.."
DIR=${TEND_BENCH_DIR:-/tmp/tend-bench-1080}
cargo build --release -q -p skill
TEND=target/release/tend
if [ ! -f "$DIR/recording.mp4" ]; then
    # The grid point-sampled, as this recording was made in sessions 5-17, so that figures compare.
    $TEND sim record --seed 7 --preset all --size 1920x1080 --seconds 40 --fps 30 --machines 4 \
        --quality 80 --format mp4 --point-sampled-grid --out "$DIR" >/dev/null
fi
speeds=()
for i in 1 2 3; do
    /usr/bin/time -f "%M" -o "$DIR/rss.txt" $TEND dry-run "$DIR/recording.mp4" --latest --json >"$DIR/run$i.json" 2>/dev/null
    s=$(python3 -c "import json,sys; d=json.loads(open(sys.argv[1]).read().strip().splitlines()[-1]); print(f\"{d['speed']:.2f}\")" "$DIR/run$i.json")
    kb=$(cat "$DIR/rss.txt")
    echo "run $i: ${s}x real time, peak RSS $((kb / 1024)) MB"
    speeds+=("$s")
done
printf '%s\n' "${speeds[@]}" | sort -n | sed -n 2p | xargs -I{} echo "median: {}x real time"
echo -n "timeline of run 1 (--latest): "
python3 skill/bench/timeline_vs_truth.py "$DIR/run1.json" "$DIR/truth.json" --from 19 | tail -1
/usr/bin/time -f "%M" -o "$DIR/rss.txt" $TEND dry-run "$DIR/recording.mp4" --realtime --json >"$DIR/realtime.json" 2>/dev/null
echo -n "timeline at the recording's pace (--realtime, peak RSS $(($(cat "$DIR/rss.txt") / 1024)) MB): "
python3 skill/bench/timeline_vs_truth.py "$DIR/realtime.json" "$DIR/truth.json" --from 19 | tail -1
