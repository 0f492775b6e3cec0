"""Reads the line shards written by `tend synth-lines` (format in skill/src/synth.rs)."""
import struct
import numpy as np

MAGIC = b"TENDLN01"
HEIGHT = 32
# Printable ASCII; index 0 is the CTC blank, so class i+1 is ALPHABET[i].
ALPHABET = "".join(chr(c) for c in range(0x20, 0x7F))


def read_shard(path):
    """Returns (images, texts): a list of uint8 arrays [32, W] and a list of strings."""
    buf = open(path, "rb").read()
    if buf[:8] != MAGIC:
        raise ValueError(f"{path}: not a tend line shard (bad magic); regenerate it with tend synth-lines")
    images, texts = [], []
    off = 8
    n = len(buf)
    while off < n:
        if off + 4 > n:
            raise ValueError(f"{path}: truncated record header at byte {off}")
        w, tl = struct.unpack_from("<HH", buf, off)
        off += 4
        text = buf[off:off + tl].decode("utf-8")
        off += tl
        size = w * HEIGHT
        if off + size > n:
            raise ValueError(f"{path}: truncated image at byte {off}")
        images.append(np.frombuffer(buf, dtype=np.uint8, count=size, offset=off).reshape(HEIGHT, w))
        off += size
        texts.append(text)
    return images, texts


def write_shard(path, images, texts):
    """Writes images ([32, W] uint8 arrays) and texts in the format read_shard reads."""
    with open(path, "wb") as f:
        f.write(MAGIC)
        for im, t in zip(images, texts):
            b = t.encode("utf-8")
            f.write(struct.pack("<HH", im.shape[1], len(b)))
            f.write(b)
            f.write(np.ascontiguousarray(im, dtype=np.uint8).tobytes())


def encode(text):
    return [ALPHABET.index(c) + 1 for c in text if c in ALPHABET]


def decode_greedy(best):
    """best: sequence of class indices per frame -> string (collapse repeats, drop blanks)."""
    out, prev = [], 0
    for k in best:
        if k != prev and k != 0:
            out.append(ALPHABET[k - 1])
        prev = k
    return "".join(out)


def levenshtein(a, b):
    if a == b:
        return 0
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def batches(images, texts, batch_size, rng, max_pixels=64 * 32 * 400):
    """Width-bucketed batches (sorted by width, chunked, shuffled), padded right with white."""
    order = np.argsort([im.shape[1] for im in images], kind="stable")
    chunks = []
    i = 0
    while i < len(order):
        w = images[order[min(i + batch_size, len(order)) - 1]].shape[1]
        bs = max(8, min(batch_size, max_pixels // (HEIGHT * w)))
        chunks.append(order[i:i + bs])
        i += bs
    rng.shuffle(chunks)
    for idx in chunks:
        w = max(images[k].shape[1] for k in idx)
        x = np.full((len(idx), 1, HEIGHT, w), 255, dtype=np.uint8)
        for j, k in enumerate(idx):
            im = images[k]
            x[j, 0, :, :im.shape[1]] = im
        yield x, [texts[k] for k in idx]
