"""Exports a trained CRNN checkpoint to ONNX with its model card and a reference input/output
pair that the Rust test `hmi-reader/tests/model_reference.rs` checks through tract.

    python export.py --checkpoint runs/crnn/best.pt --history runs/crnn/history.json --out ../models

The card's held-out figures are measured here with onnxruntime (greedy decoding, as the Rust
reader's default) on data/heldout.bin: fonts, texts and augmentation seeds never used in training.
"""
import argparse
import json
import os
import subprocess
import time

import numpy as np
import onnxruntime as ort
import torch

from data import ALPHABET, decode_greedy, levenshtein, read_shard
from model import CRNN, Exported


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--history", default=None)
    ap.add_argument("--data", default="data")
    ap.add_argument("--out", default="../models")
    ap.add_argument("--name", default="crnn")
    ap.add_argument("--camera-heldout", default=None,
                    help="also measure on this shard of camera-size held-out lines (card: heldout_camera)")
    ap.add_argument("--training-data", default=None, help="the card's training.data text, when not the default")
    ap.add_argument("--role", default=None, help="the card's role: which lines the reader gives this model")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    net = CRNN()
    net.load_state_dict(torch.load(args.checkpoint, map_location="cpu"))
    net.eval()
    model = Exported(net).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    onnx_path = os.path.join(args.out, args.name + ".onnx")
    x = torch.zeros(1, 1, 32, 160)
    torch.onnx.export(model, (x,), onnx_path, opset_version=17, dynamo=False,
                      input_names=["image"], output_names=["probs"],
                      dynamic_axes={"image": {3: "W"}, "probs": {0: "T"}})

    sess = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])

    def measure(path):
        images, texts = read_shard(path)
        errors = chars = exact = 0
        t0 = time.time()
        for im, t in zip(images, texts):
            inp = ((im.astype(np.float32) / 255.0 - 0.5) / 0.5)[None, None]
            probs = sess.run(None, {"image": inp})[0]
            pred = decode_greedy(probs.argmax(1))
            errors += levenshtein(pred, t)
            chars += len(t)
            exact += pred == t
        return images, texts, {"lines": len(texts), "cer": errors / max(chars, 1), "exact": exact / max(len(texts), 1),
                               "decoder": "greedy", "runtime": "onnxruntime " + ort.__version__,
                               "seconds": round(time.time() - t0, 1)}

    images, texts, heldout = measure(os.path.join(args.data, "heldout.bin"))
    print("heldout", heldout)
    camera = None
    if args.camera_heldout:
        camera = measure(args.camera_heldout)[2]
        print("heldout_camera", camera)

    # Reference pairs: two held-out lines of different widths, outputs from PyTorch.
    refs = []
    picks = sorted(range(len(images)), key=lambda i: images[i].shape[1])
    for i in (picks[len(picks) // 4], picks[len(picks) // 2]):
        im = images[i]
        inp = torch.from_numpy(((im.astype(np.float32) / 255.0 - 0.5) / 0.5)[None, None])
        with torch.no_grad():
            probs = model(inp).numpy()
        refs.append({"width": int(im.shape[1]), "pixels": im.reshape(-1).tolist(),
                     "probs": [round(float(v), 7) for v in probs.reshape(-1)],
                     "frames": int(probs.shape[0]), "greedy": decode_greedy(probs.argmax(1)), "truth": texts[i]})
    json.dump({"model": args.name + ".onnx", "references": refs},
              open(os.path.join(args.out, args.name + ".reference.json"), "w"))

    history = json.load(open(args.history)) if args.history else {}
    try:
        commit = subprocess.check_output(["git", "rev-parse", "HEAD"], text=True).strip()
    except Exception:
        commit = "unknown"
    card = {
        "name": args.name,
        "architecture": "CRNN: 6 conv3x3/BN/ReLU (16-32-64-64-96-96 channels, pools 2,2,(2,1),(2,1), conv (2,1)) "
                        "+ 1 BiLSTM (96 per direction) + linear to 96 classes; CTC (seed 002 §3.2)",
        "parameters": sum(p.numel() for p in net.parameters()),
        "input": "image [1, 1, 32, W] float32, W a multiple of 4; a line crop prepared by "
                 "hmi_reader::prepare_line (dark text on light, contrast stretched, height 32)",
        "output": "probs [T = W/4, 96] float32, softmax over classes; class 0 is the CTC blank, class i+1 is alphabet[i]",
        "input_height": 32,
        "width_stride": 4,
        "normalisation": {"mean": 0.5, "std": 0.5, "formula": "(x / 255 - mean) / std"},
        "alphabet": ALPHABET,
        "training": {
            "data": args.training_data or "synthetic lines from `tend synth-lines --split train` (hmi-synth): training fonts, "
                    "training texts (G-code from the LinuxCNC nc_files corpus and generated blocks, status and "
                    "alarm wording of Fanuc/Haas/Siemens/Heidenhain/Mazak/LinuxCNC, DRO values, labels, random "
                    "strings), seeds 1-8; camera degradations (perspective, blur, noise, JPEG, moire, glare, "
                    "contrast, scanlines, occlusion)",
            "lines": history.get("train_lines"),
            "samples_seen": history.get("samples_seen"),
            "minutes": history.get("minutes"),
            "machine": "2-core x86_64 CPU (AVX512-BF16), no GPU, torch " + torch.__version__ + " bf16 autocast",
            "dev_history": history.get("history"),
        },
        "heldout": dict(heldout, data="`tend synth-lines --split heldout --seed 2000 --count 3000`: held-out fonts "
                        "(LiberationSans-Regular, DejaVuSansCondensed-Bold, LiberationMono-Bold, NotoMono-Regular, "
                        "Inconsolata, DSEG7Modern, DSEG14Modern), held-out texts (hash split), unseen seed"),
        **({"heldout_camera": dict(camera, data="`tend synth-lines --split heldout --seed 2002 --count 2000 "
                                    "--camera-share 1`: the held-out fonts and texts drawn with text 5.5-9 px high, "
                                    "degraded at that size and enlarged again")} if camera else {}),
        **({"role": args.role} if args.role else {}),
        "exported_from_commit": commit,
        "exported_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    json.dump(card, open(os.path.join(args.out, args.name + ".json"), "w"), indent=1)
    print("wrote", onnx_path, os.path.getsize(onnx_path), "bytes")


if __name__ == "__main__":
    main()
