"""Export a trained checkpoint with its card: training facts from the run folder, validation from val.py.

  python card.py --ckpt runs/main/last.pt --val runs/main/val.json --out ../models
"""
import argparse
import glob
import json
import os
import re
import subprocess
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import SiamRPN
from export import export


def producer_stats(cache_dir):
    pairs, secs = 0, 0.0
    for p in glob.glob(os.path.join(cache_dir, "produce_*.log")):
        last = [l for l in open(p) if l.startswith("shard ")]
        if last:
            m = re.match(r"shard (\d+) pairs (\d+) t (\d+)s", last[-1])
            pairs += int(m.group(2))
            secs = max(secs, float(m.group(3)))
    return pairs, secs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--val", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cache", default=None)
    ap.add_argument("--val-seg", default=None, help="val.py --segments result with the tuned hp")
    ap.add_argument("--extra", default=None, help="JSON object merged into the card's training section")
    ap.add_argument("--note", default=None, help="text added to the validation section")
    a = ap.parse_args()
    ck = torch.load(a.ckpt, map_location="cpu", weights_only=False)
    args = ck["args"]
    cache = a.cache or args.get("cache")
    val = json.load(open(a.val))
    prod_pairs, prod_s = producer_stats(cache) if cache else (None, None)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    except Exception:
        commit = None
    hp = val.get("tuned_hp", val["default_hp"])
    res = val.get("tuned", val["default"])

    def short(r):
        return {k: {"success_auc": round(r[k]["auc"], 4), "precision_20px": round(r[k]["prec20"], 4),
                    "frames": r[k]["frames"],
                    "per_sequence": {s: {"success_auc": round(v["auc"], 4), "precision_20px": round(v["prec20"], 4),
                                         "frames": v["frames"]} for s, v in r[k]["per_sequence"].items()}}
                for k in ("machine", "hmi")}

    meta = {
        "training": {
            "data": {
                "recordings": "16 rendered cell recordings, `tend sim record --seed N --preset P --format frames "
                              "--seconds 20 --fps 10 --size 960x540 --machines M`, seeds 1000-1015, presets "
                              "approach/pan/lost-and-found/distractors in turn, M = 3,4,5 in turn "
                              "(siamese-tracker/train/render.sh); objects: machine and HMI boxes of every machine "
                              "with visible >= 0.6 and sides >= 8 px; template and search frames up to 30 frames apart",
                "photos": "Debian wallpapers (gnome-backgrounds, mate-backgrounds, plasma-workspace-wallpapers; "
                          "one resolution per picture), gray, longest side 800 px; random box 5-40 % of the width, "
                          "search from a perspective-jittered copy",
                "mix": f"photo share {args['photo_share']}, negative share {args['neg_share']} (of the recording "
                       "negatives 60 % distractor-aware: template of one machine/HMI, search centred on another "
                       "machine/HMI of the same kind in the same recording; the rest photo negatives)",
                "augmentation": "pysot: template shift 4 px, scale 0.05; search shift 64 px, scale 0.18 per axis, "
                                "blur (p 0.25), contrast/brightness/gamma/noise jitter on gray; no flips",
                "not_used": "seeds < 1000 (evaluation), /work/shared/data/tracking, examples/recordings/demo",
            },
            "method": "backbone frozen (eval-mode BN, no grad); its features for each augmented pair computed once "
                      "by produce.py (2 processes, 1 thread each) into a growing pool; train.py trains neck + head "
                      "(22,942 params) on batches drawn from the pool, each pair reused at most ~4x; labels as pysot "
                      "(pos IoU > 0.6, max 16; neg < 0.3; 64 in all; negatives near the distractor for negative pairs), "
                      "loss CE(pos)/2 + CE(neg)/2 + 1.2 x weighted L1 (loc), AdamW lr 3e-3 wd 1e-4, warm-up 100 steps, "
                      "cosine over the time budget, batch 32",
            "distinct_pairs": prod_pairs,
            "pairs_seen": ck["pairs_seen"],
            "steps": ck["step"],
            "train_wall_s": round(ck["elapsed_s"]),
            "feature_producer_wall_s": prod_s,
            "machine": "2 shared vCPU (AMD EPYC), no GPU, other jobs running; torch 2.15.0, 1 thread per process",
            "checkpoint": os.path.relpath(os.path.abspath(a.ckpt), os.path.dirname(os.path.abspath(__file__))),
            "commit_at_export": commit,
        },
        "validation": {
            "data": "rendered recordings seeds 1900-1903 (presets distractors, approach, pan, lost-and-found), "
                    "10 s at 30 fps, 960x540, 4 machines; target machine and its HMI; one-pass (OTB), init on the "
                    "first frame with a box, no re-init; frames without a box skipped",
            "tracker": "pysot siamrpn_tracker.py post-processing (val.py) on these ONNX graphs in onnxruntime",
            "postprocess_hp": hp,
            "postprocess_hp_defaults_pysot": val["default_hp"],
            "metrics_tuned_hp": short(res),
            "metrics_pysot_default_hp": short(val["default"]),
            "note": "the hyper-parameters were tuned on these same validation recordings; they are a dev set, "
                    "not a test set",
        },
    }
    if a.val_seg:
        vs = json.load(open(a.val_seg))
        meta["validation"]["segments"] = {
            "protocol": "re-init at the start of every run of >= 10 frames where the target box is known, track to "
                        "its end (no luck of re-finding a target that left the view; init boxes can be slivers "
                        "at the frame border)",
            "postprocess_hp": vs["default_hp"], "metrics": short(vs["default"])}
    if a.extra:
        meta["training"].update(json.loads(a.extra))
    if a.note:
        meta["validation"]["checkpoint_choice"] = a.note
    m = SiamRPN(C=ck["C"], pretrained=False)
    m.load_state_dict(ck["model"])
    card = export(m, a.out, meta)
    print(json.dumps(card["torch_vs_onnxruntime_max_abs_diff"]))


if __name__ == "__main__":
    main()
