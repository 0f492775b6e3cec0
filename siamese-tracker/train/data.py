"""Training pairs for the SiamRPN (pysot-style), generated on the fly from

  * rendered cell recordings (`tend sim record ... --format frames`): machines and HMIs of every machine,
    template and search from frames up to MAX_GAP apart; distractor-aware negatives (template of one machine,
    search centred on another look-alike machine / HMI of the same frame, all anchors negative), DaSiamRPN-style;
  * still photos (Debian wallpaper packages): a random box, search from a warped copy of the photo
    (perspective, shift, scale, blur, noise, brightness).

Images are gray uint8 (cv2 BGR2GRAY = 0.299R+0.587G+0.114B); crops use the mean gray value as padding.
"""
import glob
import json
import math
import os

import cv2
import numpy as np

from model import EXEMPLAR, SEARCH, STRIDE, K, train_anchors

CONTEXT = 0.5


def sz_of(w, h):
    p = CONTEXT * (w + h)
    return math.sqrt((w + p) * (h + p))


def crop_affine(img, cx, cy, side_x, side_y, out, pad):
    """Crop a (side_x x side_y) window centred at (cx,cy) resized to out x out; returns (crop, a, b)
    with crop coords u = a*(x - cx) + out/2 etc. (pysot-like corner convention: crop pixel centres)."""
    # pysot crop_hwc uses bbox corners: a = (out-1)/(x2-x1), c = -a*x1
    x1, y1 = cx - (side_x - 1) / 2, cy - (side_y - 1) / 2
    ax = (out - 1) / max(side_x - 1, 1e-3)
    ay = (out - 1) / max(side_y - 1, 1e-3)
    M = np.array([[ax, 0, -ax * x1], [0, ay, -ay * y1]], dtype=np.float32)
    c = cv2.warpAffine(img, M, (out, out), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=float(pad))
    return c, M


def map_box(M, box):
    x, y, w, h = box
    x1 = M[0, 0] * x + M[0, 2]
    y1 = M[1, 1] * y + M[1, 2]
    x2 = M[0, 0] * (x + w) + M[0, 2]
    y2 = M[1, 1] * (y + h) + M[1, 2]
    return np.array([x1, y1, x2, y2], dtype=np.float32)


def photometric(c, rng, strong=True):
    c = c.astype(np.float32)
    if rng.rand() < 0.8:  # contrast / brightness
        a = rng.uniform(0.6, 1.4) if strong else rng.uniform(0.85, 1.15)
        b = rng.uniform(-40, 40) if strong else rng.uniform(-15, 15)
        m = c.mean()
        c = (c - m) * a + m + b
    if rng.rand() < 0.3:  # gamma
        g = rng.uniform(0.7, 1.4)
        c = 255.0 * (np.clip(c, 0, 255) / 255.0) ** g
    if strong and rng.rand() < 0.25:  # blur (pysot search BLUR 0.2)
        k = int(rng.choice([3, 5, 7]))
        c = cv2.GaussianBlur(c, (k, k), rng.uniform(0.5, 2.0))
    if rng.rand() < 0.3:
        c = c + rng.randn(*c.shape).astype(np.float32) * rng.uniform(1, 8)
    return np.clip(c, 0, 255).astype(np.uint8)


class AnchorTarget:
    """pysot AnchorTarget: positive IoU > 0.6 (max 16), negative < 0.3 (64 total); negatives only for neg pairs."""

    def __init__(self, score_size, thr_high=0.6, thr_low=0.3, pos_num=16, total_num=64, neg_num=16):
        self.S = score_size
        self.corner, self.center = train_anchors(score_size)
        self.thr_high, self.thr_low = thr_high, thr_low
        self.pos_num, self.total_num, self.neg_num = pos_num, total_num, neg_num

    def __call__(self, target, rng, neg=False):
        S = self.S
        cls = -1 * np.ones((K, S, S), dtype=np.int64)
        delta = np.zeros((4, K, S, S), dtype=np.float32)
        dw = np.zeros((K, S, S), dtype=np.float32)

        def select(pos, keep):
            n = pos[0].shape[0]
            if n <= keep:
                return pos, n
            s = rng.permutation(n)[:keep]
            return tuple(p[s] for p in pos), keep

        tx1, ty1, tx2, ty2 = target
        tcx, tcy, tw, th = (tx1 + tx2) / 2, (ty1 + ty2) / 2, tx2 - tx1, ty2 - ty1
        if neg:
            l, r = S // 2 - 3, S // 2 + 3 + 1
            cls[:, l:r, l:r] = 0
            cx = S // 2 + int(np.ceil((tcx - SEARCH // 2) / STRIDE + 0.5))
            cy = S // 2 + int(np.ceil((tcy - SEARCH // 2) / STRIDE + 0.5))
            l, r = max(0, cx - 3), min(S, cx + 4)
            u, d = max(0, cy - 3), min(S, cy + 4)
            cls[:, u:d, l:r] = 0
            n, _ = select(np.where(cls == 0), self.neg_num)
            cls[:] = -1
            cls[n] = 0
            return cls, delta, dw
        x1, y1, x2, y2 = self.corner
        cx, cy, w, h = self.center
        delta[0] = (tcx - cx) / w
        delta[1] = (tcy - cy) / h
        delta[2] = np.log(max(tw, 1.0) / w)
        delta[3] = np.log(max(th, 1.0) / h)
        ix = np.maximum(0, np.minimum(x2, tx2) - np.maximum(x1, tx1))
        iy = np.maximum(0, np.minimum(y2, ty2) - np.maximum(y1, ty1))
        inter = ix * iy
        ov = inter / (w * h + tw * th - inter)
        pos = np.where(ov > self.thr_high)
        negs = np.where(ov < self.thr_low)
        pos, pn = select(pos, self.pos_num)
        negs, _ = select(negs, self.total_num - self.pos_num)
        cls[pos] = 1
        dw[pos] = 1. / (pn + 1e-6)
        cls[negs] = 0
        return cls, delta, dw


def load_gray(path, max_side=None):
    im = cv2.imread(path, cv2.IMREAD_COLOR)
    if im is None:
        return None
    if max_side and max(im.shape[:2]) > max_side:
        s = max_side / max(im.shape[:2])
        im = cv2.resize(im, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(im, cv2.COLOR_BGR2GRAY)


class Recording:
    """One rendered recording: per frame a list of objects (kind, machine id, box) and lazy gray frames."""

    def __init__(self, d, cache=True, min_side=8, min_vis=0.6):
        self.d = d
        t = json.load(open(os.path.join(d, "truth.json")))
        self.frames = sorted(glob.glob(os.path.join(d, "frames", "*.jpg")) + glob.glob(os.path.join(d, "frames", "*.png")))
        self.objs = []  # per frame: dict (kind, id) -> box
        for f in t["frames"]:
            o = {}
            for m in f["machines"]:
                for kind in ("machine", "hmi"):
                    b = m[kind]["bbox"]
                    if b is None or m[kind].get("visible", 1.0) < min_vis:
                        continue
                    if b[2] < min_side or b[3] < min_side:
                        continue
                    o[(kind, m["id"])] = (b, m["target"])
            self.objs.append(o)
        self.objs = self.objs[:len(self.frames)]
        self.cache = {} if cache else None

    def img(self, i):
        if self.cache is not None and i in self.cache:
            return self.cache[i]
        im = load_gray(self.frames[i])
        if self.cache is not None:
            self.cache[i] = im
        return im


class PairSampler:
    def __init__(self, rec_dirs, photo_paths, score_size, photo_share=0.3, neg_share=0.2,
                 distractor_share=0.6, max_gap=30, seed=0):
        self.recs = [Recording(d) for d in rec_dirs]
        self.recs = [r for r in self.recs if any(r.objs)]
        self.photos = []
        for p in photo_paths:
            g = load_gray(p, max_side=800)
            if g is not None and min(g.shape) >= 200:
                self.photos.append(g)
        self.target = AnchorTarget(score_size)
        self.photo_share, self.neg_share, self.distractor_share = photo_share, neg_share, distractor_share
        self.max_gap = max_gap
        self.rng = np.random.RandomState(seed)

    # ---- crops
    def template_crop(self, img, box, rng):
        x, y, w, h = box
        cx, cy = x + w / 2, y + h / 2
        s = sz_of(w, h)
        # pysot template aug: shift 4, scale 0.05 (in crop px)
        sc = 1 + rng.uniform(-0.05, 0.05)
        s = s * sc
        k = s / EXEMPLAR
        cx += rng.uniform(-4, 4) * k
        cy += rng.uniform(-4, 4) * k
        pad = img.mean()
        c, _ = crop_affine(img, cx, cy, s, s, EXEMPLAR, pad)
        return photometric(c, rng, strong=False)

    def search_crop(self, img, box, rng, ref_size=None):
        """Search window 255 around box with pysot search aug (shift 64 px, scale 0.18 per axis)."""
        x, y, w, h = box
        cx, cy = x + w / 2, y + h / 2
        s = sz_of(*(ref_size if ref_size is not None else (w, h))) * SEARCH / EXEMPLAR
        sx = s * (1 + rng.uniform(-0.18, 0.18))
        sy = s * (1 + rng.uniform(-0.18, 0.18))
        cx += rng.uniform(-64, 64) * sx / SEARCH
        cy += rng.uniform(-64, 64) * sy / SEARCH
        pad = img.mean()
        c, M = crop_affine(img, cx, cy, sx, sy, SEARCH, pad)
        return photometric(c, rng, strong=True), map_box(M, box)

    # ---- sources
    def rec_pair(self, rng, neg):
        for _ in range(50):
            r = self.recs[rng.randint(len(self.recs))]
            i = rng.randint(len(r.objs))
            if not r.objs[i]:
                continue
            keys = list(r.objs[i].keys())
            key = keys[rng.randint(len(keys))]
            zbox = r.objs[i][key][0]
            j = int(np.clip(i + rng.randint(-self.max_gap, self.max_gap + 1), 0, len(r.objs) - 1))
            if neg:
                # distractor: same kind, different machine, in frame j
                others = [k for k in r.objs[j] if k[0] == key[0] and k[1] != key[1]]
                if not others:
                    continue
                k2 = others[rng.randint(len(others))]
                z = self.template_crop(r.img(i), zbox, rng)
                x, tb = self.search_crop(r.img(j), r.objs[j][k2][0], rng)
                return z, x, tb
            if key not in r.objs[j]:
                continue
            z = self.template_crop(r.img(i), zbox, rng)
            x, tb = self.search_crop(r.img(j), r.objs[j][key][0], rng)
            return z, x, tb
        return None

    def random_box(self, img, rng):
        H, W = img.shape
        for _ in range(20):
            w = W * rng.uniform(0.05, 0.4)
            h = w * math.exp(rng.uniform(-1.0, 1.0))
            if h > H * 0.5 or h < 12 or w < 12:
                continue
            x = rng.uniform(0, W - w)
            y = rng.uniform(0, H - h)
            return [x, y, w, h]
        return [W * 0.4, H * 0.4, W * 0.2, H * 0.2]

    def photo_pair(self, rng, neg):
        img = self.photos[rng.randint(len(self.photos))]
        H, W = img.shape
        zbox = self.random_box(img, rng)
        z = self.template_crop(img, zbox, rng)
        if neg:
            if rng.rand() < 0.5:  # other photo
                img2 = self.photos[rng.randint(len(self.photos))]
            else:
                img2 = img
            b2 = self.random_box(img2, rng)
            x, tb = self.search_crop(img2, b2, rng)
            return z, x, tb
        # warped copy: small perspective + rotation around the box
        x0, y0, w, h = zbox
        src = np.float32([[0, 0], [W, 0], [W, H], [0, H]])
        j = 0.04 * min(W, H)
        dst = src + rng.uniform(-j, j, size=(4, 2)).astype(np.float32)
        P = cv2.getPerspectiveTransform(src, dst)
        warped = cv2.warpPerspective(img, P, (W, H), borderMode=cv2.BORDER_REFLECT)
        corners = np.float32([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]]).reshape(-1, 1, 2)
        wc = cv2.perspectiveTransform(corners, P).reshape(-1, 2)
        bx1, by1 = wc.min(0)
        bx2, by2 = wc.max(0)
        x, tb = self.search_crop(warped, [bx1, by1, bx2 - bx1, by2 - by1], rng)
        return z, x, tb

    def sample(self, rng=None):
        rng = rng or self.rng
        neg = rng.rand() < self.neg_share
        out = None
        if self.photos and (not self.recs or rng.rand() < self.photo_share):
            out = self.photo_pair(rng, neg)
        else:
            # negatives from recordings: distractor-aware share, rest random photo/other-recording negatives
            if neg and rng.rand() > self.distractor_share and self.photos:
                out = self.photo_pair(rng, True)
            else:
                out = self.rec_pair(rng, neg)
                if out is None:
                    out = self.photo_pair(rng, neg) if self.photos else None
        if out is None:
            return self.sample(rng)
        z, x, tb = out
        cls, delta, dw = self.target(tb, rng, neg=neg)
        return z, x, cls, delta, dw, neg

    def batch(self, n, rng=None):
        zs, xs, cs, ds, ws, ns = [], [], [], [], [], []
        for _ in range(n):
            z, x, c, d, w, ng = self.sample(rng)
            zs.append(z); xs.append(x); cs.append(c); ds.append(d); ws.append(w); ns.append(ng)
        return (np.stack(zs)[:, None], np.stack(xs)[:, None], np.stack(cs), np.stack(ds), np.stack(ws),
                np.array(ns))


def photo_list():
    out = []
    for root in ("/usr/share/backgrounds", "/usr/share/wallpapers"):
        for ext in ("jpg", "jpeg", "png", "webp"):
            out += glob.glob(os.path.join(root, "**", f"*.{ext}"), recursive=True)
    # plasma wallpapers ship several resolutions of the same picture: keep the largest <= 1920 wide per folder
    by_dir = {}
    for p in sorted(set(out)):
        if "/wallpapers/" in p and "/contents/images" in p:
            d = p.split("/contents/images")[0]
            by_dir.setdefault(d, []).append(p)
        else:
            by_dir[p] = [p]
    keep = []
    for d, ps in by_dir.items():
        if len(ps) == 1:
            keep.append(ps[0])
        else:
            def w(p):
                b = os.path.basename(p).split(".")[0]
                try:
                    return int(b.split("x")[0])
                except ValueError:
                    return 0
            ok = [p for p in ps if w(p) <= 1920] or ps
            keep.append(max(ok, key=w))
    return keep
