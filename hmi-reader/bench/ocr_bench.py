"""OCR benchmark: tend, Tesseract 5 and RapidOCR (PP-OCRv4) on the same lines, in one run.

    python hmi-reader/bench/ocr_bench.py [--tend target/release/tend] [--synthetic N] [--out DIR]

Sets:
  * synthetic held-out lines: `tend synth-lines --split heldout --preview` (fonts, texts and
    seeds never used in training), raw camera-like RGB crops;
  * real lines: hmi-reader/bench/real_labels.json, cut from the LinuxCNC screenshots in
    ../shared/data/hmi/linuxcnc-screens (skipped when ../shared is absent);
  * full screens: the same screenshots whole, and rendered 1280x800 screens.

Every engine gets the same crop files. Tesseract (--oem 1, --psm 7 and --psm 13, dictionaries
off) gets them prepared the way its documentation asks (dark text on light, x-height ~20-30 px,
white border): it reads raw dark-theme crops far worse. RapidOCR runs recognition only on line
crops (use_det=False) and its full pipeline on whole screens. Prints a Markdown table with the
ratios; writes results.json to --out.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
SHARED = os.path.abspath(os.path.join(ROOT, "..", "shared"))


def norm(s):
    return " ".join(s.split())


def lev(a, b):
    if a == b:
        return 0
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def score(preds, truths):
    e = sum(lev(norm(p), norm(t)) for p, t in zip(preds, truths))
    n = sum(len(norm(t)) for t in truths)
    ex = sum(norm(p) == norm(t) for p, t in zip(preds, truths))
    return {"cer": e / max(n, 1), "exact": ex / max(len(truths), 1), "lines": len(truths)}


def tesseract_prep(path, out):
    """Dark on light, height 64 (x-height ~25 px), 10 px white border."""
    im = np.asarray(Image.open(path).convert("L")).astype(np.float32)
    border = np.concatenate([im[0], im[-1], im[:, 0], im[:, -1]])
    t = (im.min() + im.max()) / 2
    if np.median(border) < t:
        im = 255 - im
    lo, hi = np.percentile(im, 1), np.percentile(im, 99)
    if hi > lo:
        im = np.clip((im - lo) * 255.0 / (hi - lo), 0, 255)
    h, w = im.shape
    nw = max(1, round(w * 64 / h))
    img = Image.fromarray(im.astype(np.uint8)).resize((nw, 64), Image.BICUBIC)
    canvas = Image.new("L", (nw + 20, 84), 255)
    canvas.paste(img, (10, 10))
    canvas.save(out)


def run_tend(tend, files, single_line=True, extra=()):
    args = [tend, "read-hmi", "--json"] + (["--single-line"] if single_line else []) + list(extra) + files
    t0 = time.perf_counter()
    out = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    recs = [json.loads(l) for l in out.stdout.splitlines() if l.strip()]
    by = {r["image"]: r for r in recs}
    texts, ms = [], []
    for f in files:
        r = by.get(f, {})
        lines = r.get("lines", [])
        texts.append(" ".join(l["text"] for l in lines))
        ms.append(r.get("elapsed_ms", float("nan")))
    return texts, ms, wall, recs


def run_tesseract(files, psm, tmp):
    prepped = []
    for i, f in enumerate(files):
        p = os.path.join(tmp, f"tess_{i:05}.png")
        tesseract_prep(f, p)
        prepped.append(p)
    lst = os.path.join(tmp, "list.txt")
    open(lst, "w").write("\n".join(prepped) + "\n")
    cmd = ["tesseract", lst, "stdout", "--oem", "1", "--psm", str(psm), "-l", "eng",
           "-c", "load_system_dawg=0", "-c", "load_freq_dawg=0"]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    pages = out.stdout.split("\f")
    texts = [norm(p) for p in pages[:len(files)]]
    texts += [""] * (len(files) - len(texts))
    return texts, wall


def run_rapidocr_lines(engine, files):
    texts, ms = [], []
    for f in files:
        img = np.asarray(Image.open(f).convert("RGB"))[:, :, ::-1].copy()
        t0 = time.perf_counter()
        res, _ = engine(img, use_det=False, use_cls=False, use_rec=True)
        ms.append((time.perf_counter() - t0) * 1000)
        texts.append(res[0][0] if res else "")
    return texts, ms


def line_set(name, files, truths, tend, engine, tmp, rows):
    print(f"== {name}: {len(files)} lines", file=sys.stderr)
    r = {}
    t_texts, t_ms, t_wall, _ = run_tend(tend, files)
    r["tend"] = dict(score(t_texts, truths), ms_per_line=statistics.median(t_ms), wall_s=t_wall,
                     lines_per_s=len(files) / t_wall)
    tb_texts, _, tb_wall, _ = run_tend(tend, files, extra=("--beam", "8"))
    r["tend (beam 8)"] = dict(score(tb_texts, truths), lines_per_s=len(files) / tb_wall)
    for psm in (7, 13):
        x, wall = run_tesseract(files, psm, tmp)
        r[f"tesseract --psm {psm}"] = dict(score(x, truths), ms_per_line=wall * 1000 / len(files), wall_s=wall,
                                           lines_per_s=len(files) / wall)
    if engine is not None:
        x, ms = run_rapidocr_lines(engine, files)
        r["rapidocr (PP-OCRv4 rec)"] = dict(score(x, truths), ms_per_line=statistics.median(ms),
                                            wall_s=sum(ms) / 1000, lines_per_s=len(files) / (sum(ms) / 1000))
    rows[name] = r
    examples = [(t, p) for t, p in zip(truths, t_texts) if norm(t) != norm(p)][:15]
    r["tend_errors_sample"] = examples
    return r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tend", default=os.path.join(ROOT, "target", "release", "tend"))
    ap.add_argument("--synthetic", type=int, default=2000)
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "ocr-bench"))
    ap.add_argument("--no-rapidocr", action="store_true")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    engine = None
    if not args.no_rapidocr:
        from rapidocr_onnxruntime import RapidOCR
        engine = RapidOCR()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        # Synthetic held-out lines.
        syn = os.path.join(tmp, "syn")
        gcode = [a for d in [os.path.join(SHARED, "data", "gcode")] if os.path.isdir(d) for a in ("--gcode", d)]
        subprocess.run([args.tend, "synth-lines", "--split", "heldout", "--seed", "2001", "--count",
                        str(args.synthetic), "--preview", "--out", syn] + gcode, check=True)
        files, truths = [], []
        for line in open(os.path.join(syn, "labels.tsv")):
            name, _font, text = line.rstrip("\n").split("\t", 2)
            files.append(os.path.join(syn, name.replace(".png", "_raw.png")))
            truths.append(text)
        line_set("synthetic held-out lines", files, truths, args.tend, engine, tmp, rows)

        # Real screenshot lines.
        labels = os.path.join(HERE, "real_labels.json")
        screens_dir = os.path.join(SHARED, "data", "hmi", "linuxcnc-screens")
        if os.path.isdir(screens_dir):
            real = os.path.join(tmp, "real")
            os.makedirs(real)
            files, truths = [], []
            for entry in json.load(open(labels))["images"]:
                im = Image.open(os.path.join(screens_dir, entry["image"])).convert("RGB")
                for k, l in enumerate(entry["lines"]):
                    x, y, w, h = l["bbox"]
                    p = os.path.join(real, f"{entry['image'][:-4]}_{k:02}.png")
                    im.crop((x, y, x + w, y + h)).save(p)
                    files.append(p)
                    truths.append(l["text"])
            line_set("real LinuxCNC screenshot lines", files, truths, args.tend, engine, tmp, rows)

            # Full screens.
            shots = sorted(os.path.join(screens_dir, f) for f in os.listdir(screens_dir) if f.endswith(".png"))
            full = {}
            _, t_ms, _, recs = run_tend(args.tend, shots, single_line=False)
            full["tend"] = {"ms_per_screen_median": statistics.median(t_ms),
                            "lines_per_screen": statistics.median(len(r.get("lines", [])) for r in recs)}
            for psm in (3, 6):
                ts = []
                for s in shots:
                    t0 = time.perf_counter()
                    subprocess.run(["tesseract", s, "stdout", "--oem", "1", "--psm", str(psm)], capture_output=True)
                    ts.append((time.perf_counter() - t0) * 1000)
                full[f"tesseract --psm {psm}"] = {"ms_per_screen_median": statistics.median(ts)}
            if engine is not None:
                ts = []
                for s in shots:
                    img = np.asarray(Image.open(s).convert("RGB"))[:, :, ::-1].copy()
                    t0 = time.perf_counter()
                    engine(img)
                    ts.append((time.perf_counter() - t0) * 1000)
                full["rapidocr (det+rec)"] = {"ms_per_screen_median": statistics.median(ts)}
            rows["full LinuxCNC screenshots"] = full

        # Rendered 1280x800 screens.
        rendered = []
        for style in ("fanuc", "axis", "haas", "segment"):
            for seed in (1, 2, 3):
                p = os.path.join(tmp, f"screen_{style}_{seed}.png")
                subprocess.run([args.tend, "synth-screen", "--style", style, "--seed", str(seed), "--out", p], check=True)
                rendered.append(p)
        _, t_ms, _, _ = run_tend(args.tend, rendered, single_line=False)
        rows["rendered 1280x800 screens"] = {"tend": {"ms_per_screen_median": statistics.median(t_ms),
                                                      "ms_per_screen_max": max(t_ms)}}

    json.dump(rows, open(os.path.join(args.out, "results.json"), "w"), indent=1)
    for name, r in rows.items():
        print(f"\n### {name}\n")
        engines = [k for k in r if not k.startswith("tend_errors")]
        if "cer" in r.get("tend", {}):
            print("| engine | lines | CER | exact lines | ms/line | lines/s |")
            print("|---|---|---|---|---|---|")
            for k in engines:
                v = r[k]
                print(f"| {k} | {v['lines']} | {v['cer']:.2%} | {v['exact']:.1%} | {v.get('ms_per_line', float('nan')):.1f} | {v['lines_per_s']:.1f} |")
            t = r["tend"]
            for k in engines:
                if k != "tend" and "lines_per_s" in r[k]:
                    print(f"- tend vs {k}: {t['lines_per_s'] / r[k]['lines_per_s']:.1f}x lines/s, "
                          f"CER {t['cer']:.2%} vs {r[k]['cer']:.2%}")
        else:
            print("| engine | ms per screen (median) |")
            print("|---|---|")
            for k in engines:
                print(f"| {k} | {r[k]['ms_per_screen_median']:.0f} |")


if __name__ == "__main__":
    main()
