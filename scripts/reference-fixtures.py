#!/usr/bin/env python3
"""Reference fixtures for the VPR descriptor, computed with OpenCV and numpy themselves.

Writes, for six synthetic 260 x 346 event-frame images (channel 0 = OFF counts, channel 1 =
the reference's unused channel, channel 2 = ON counts), every intermediate of the reference
pipeline's descriptor and matching steps (its steps 6-8: grey conversion, INTER_AREA resize,
patch normalisation, mean absolute difference, top-1):

  frame-K.png          the input, written with cv2.imwrite as the reference's frames are
  equalised-K.png      cv2.equalizeHist on each of the three channels separately
  grey-K.png           cv2.cvtColor(equalised, cv2.COLOR_BGR2GRAY)
  resized.npy          uint8 (6, 65, 86): cv2.resize(grey, None, fx=0.25, fy=0.25, INTER_AREA)
  descriptors.npy      float64 (6, 5590): 8 x 8 patch normalisation, flattened row-major
  distances.npy        float64 (3, 3): D[r, q] = mean |d_r - d_q|, references 0-2, queries 3-5
  top1.npy             int64 (3,): argmin over references of D[:, q] (first on ties)
  manifest.txt         package versions, the tie values each frame contains, top-1

Frames 0-2 are references, 3-5 queries. The equalisation inputs are chosen so that
255 * cumsum / (N - h[0]) is exactly k + 0.5 for many k (non-zero pixel counts 510, 170,
1020 and 102 make the scale an exact f32), where round-half-to-even and round-half-up give
different tables; the script checks that every such frame has at least one of them in its
equalised output, and (frames 0, 1, 3) that a half-up table also changes the resized image. Patch normalisation is written here from its definition in numpy (it is not
an OpenCV call): full 8 x 8 tiles become (v - mean) / std with the population std, a constant
tile becomes zeros, row 64 and columns 80-85 keep their raw grey values.

Usage: reference-fixtures.py OUTPUT_DIR
"""

import sys
from importlib.metadata import version
from pathlib import Path

import cv2
import numpy as np

H, W = 260, 346
N = H * W
SEED = 20220


def place(rng, values, centres, spread):
    """A channel with `values` (one per pixel) at distinct positions clustered around
    `centres` (row, col) with Gaussian `spread` pixels."""
    ch = np.zeros(N, dtype=np.uint8)
    taken = set()
    out = []
    i = 0
    while len(out) < len(values):
        cy, cx = centres[i % len(centres)]
        i += 1
        y = int(round(rng.normal(cy, spread)))
        x = int(round(rng.normal(cx, spread)))
        if not (0 <= y < H and 0 <= x < W):
            continue
        k = y * W + x
        if k in taken:
            continue
        taken.add(k)
        out.append(k)
    ch[np.array(out)] = np.array(values, dtype=np.uint8)
    return ch.reshape(H, W)


def tie_values(rng, m, top):
    """`m` values in 1..top with mostly odd counts per value, shuffled: cumulative sums then
    take odd and even values, so with an exact scale of 255/m many table entries are ties."""
    counts = []
    left = m
    for v in range(1, top):
        c = int(rng.integers(1, 2 * m // top)) | 1
        c = min(c, left - (top - v))
        counts.append(c)
        left -= c
    counts.append(left)
    vals = np.repeat(np.arange(1, top + 1), counts)
    rng.shuffle(vals)
    return vals


def geometric_values(rng, m, p):
    """`m` counts drawn from a geometric distribution (event counts), wrapped mod 256 as the
    reference's uint8 frames store them."""
    return (rng.geometric(p, size=m) % 256).astype(np.uint8)


def scene(rng, k):
    return [(float(rng.uniform(20, H - 20)), float(rng.uniform(20, W - 20))) for _ in range(k)]


def shifted(centres, dy, dx):
    return [(y + dy, x + dx) for y, x in centres]


def frames():
    rng = np.random.default_rng(SEED)
    a, b, c = scene(rng, 5), scene(rng, 6), scene(rng, 4)
    zero = np.zeros((H, W), dtype=np.uint8)
    out = []
    # 0: reference, scene A: ON 510 non-zero (scale 0.5), OFF 170 (scale 1.5).
    out.append((place(rng, tie_values(rng, 170, 9), a, 14), zero,
                place(rng, tie_values(rng, 510, 12), a, 10)))
    # 1: reference, scene B: ON 1020 (scale 0.25), OFF 102 (scale 2.5).
    out.append((place(rng, tie_values(rng, 102, 7), b, 12), zero,
                place(rng, tie_values(rng, 1020, 16), b, 12)))
    # 2: reference, scene C: ON geometric counts plus a 32 x 32 block of 9 (a constant tile of
    # the downsampled image), OFF empty (the identity branch of equalisation).
    on = place(rng, geometric_values(rng, 2500, 0.3), c, 18)
    on[64:96, 160:192] = 9
    out.append((zero.copy(), zero, on))
    # 3: query like 1: scene B moved, ON 510 (ties), OFF 170 (ties).
    out.append((place(rng, tie_values(rng, 170, 8), shifted(b, 3, -4), 12), zero,
                place(rng, tie_values(rng, 510, 10), shifted(b, 3, -4), 12)))
    # 4: query like 2: scene C moved, channel 1 a pattern of 16 x 16 squares of 3..6 (the
    # smallest value present is 3, not 0), ON geometric, OFF geometric.
    yy, xx = np.mgrid[0:H, 0:W]
    g = (3 + (yy // 16 + xx // 16) % 4).astype(np.uint8)
    out.append((place(rng, geometric_values(rng, 900, 0.5), shifted(c, -5, 6), 15), g,
                place(rng, geometric_values(rng, 2300, 0.3), shifted(c, -5, 6), 18)))
    # 5: query like 0: scene A moved, channel 1 constant 7 (returned unchanged), ON 1020
    # (ties), OFF geometric.
    g = np.full((H, W), 7, dtype=np.uint8)
    out.append((place(rng, geometric_values(rng, 400, 0.4), shifted(a, 4, 2), 14), g,
                place(rng, tie_values(rng, 1020, 14), shifted(a, 4, 2), 10)))
    frames = [np.dstack(f) for f in out]
    notes = {}
    # Frame 5's channel-0 values give no grey crossing for its ties; three frames suffice.
    for k in (0, 1, 3):
        frames[k], notes[k] = make_tie_visible(frames[k])
    return frames, notes


def opencv_small(img):
    """The downsampled grey image of `img` by OpenCV."""
    eq = cv2.merge([cv2.equalizeHist(c) for c in cv2.split(img)])
    grey = cv2.cvtColor(eq, cv2.COLOR_BGR2GRAY)
    return cv2.resize(grey, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)


def half_up_small(img):
    """`opencv_small` with every equalisation table rounded half up instead."""
    eq = []
    for c in range(3):
        ch = np.ascontiguousarray(img[:, :, c])
        lut = half_up_lut(ch)
        eq.append(cv2.equalizeHist(ch) if lut is None else lut[ch])
    grey = cv2.cvtColor(np.dstack(eq), cv2.COLOR_BGR2GRAY)
    return cv2.resize(grey, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)


def make_tie_visible(img):
    """Gathers 16 channel-2 pixels of one tie value, and 16 channel-0 pixels of one value (or
    none), into an empty, aligned 4 x 4 block beside other events. The histograms, hence the
    tables, are unchanged; the channel-0 value is chosen so that the grey value crosses a
    rounding step where the channel-2 table entry does, so that rounding the table half up
    changes the downsampled image, not only the equalised channel. Returns the frame and a
    note."""
    planes = [np.ascontiguousarray(img[:, :, c]) for c in range(3)]
    eqs = [cv2.equalizeHist(p) for p in planes]
    on, off = planes[2], planes[0]
    up = half_up_lut(on)
    h_on = np.bincount(on.ravel(), minlength=256)
    h_off = np.bincount(off.ravel(), minlength=256)
    g_eq = int(eqs[1][0, 0]) if planes[1].min() == planes[1].max() else None
    if g_eq is None:
        raise SystemExit("channel 1 must be constant in a frame whose tie is made visible")
    nonzero = img.any(axis=2)

    def grey(b, r):
        px = np.array([[[b, g_eq, r]]], dtype=np.uint8)
        return int(cv2.cvtColor(px, cv2.COLOR_BGR2GRAY)[0, 0])

    for v in range(1, 256):
        if h_on[v] < 16:
            continue
        even = int(eqs[2][on == v][0])
        if up[v] == even:
            continue
        for w in [0] + [w for w in range(1, 256) if h_off[w] >= 16]:
            e = int(eqs[0][off == w][0]) if w else 0
            if grey(e, even) == grey(e, int(up[v])):
                continue
            for r in range(0, 256, 4):
                for c in range(0, 320, 4):
                    tr, tc = r // 32 * 32, c // 32 * 32
                    if nonzero[r:r + 4, c:c + 4].any():
                        continue
                    if not nonzero[tr:tr + 32, tc:tc + 32].any():
                        continue
                    cand = img.copy()
                    ys, xs = np.nonzero(on == v)
                    cand[ys[:16], xs[:16], 2] = 0
                    cand[r:r + 4, c:c + 4, 2] = v
                    if w:
                        ys, xs = np.nonzero(off == w)
                        cand[ys[:16], xs[:16], 0] = 0
                        cand[r:r + 4, c:c + 4, 0] = w
                    if not np.array_equal(half_up_small(cand), opencv_small(cand)):
                        return cand, (
                            f"channel-2 value {v} and channel-0 value {w} gathered into rows "
                            f"{r}-{r + 3}, columns {c}-{c + 3}"
                        )
    raise SystemExit("no placement makes the tie visible in the resized image")


def patch_normalise(img, side=8):
    """8 x 8 patch normalisation of a uint8 image into float64, from its definition."""
    out = img.astype(np.float64)
    rows, cols = img.shape[0] // side, img.shape[1] // side
    for i in range(rows):
        for j in range(cols):
            tile = out[i * side:(i + 1) * side, j * side:(j + 1) * side]
            mean = tile.mean()
            std = tile.std()
            if std == 0:
                std = 0.1
            out[i * side:(i + 1) * side, j * side:(j + 1) * side] = (tile - mean) / std
    return out


def half_up_lut(channel):
    """equalizeHist's table with round-half-up instead of OpenCV's rounding, in f32 (for the
    tie check only)."""
    hist = np.bincount(channel.ravel(), minlength=256)
    i0 = int(np.flatnonzero(hist)[0])
    if hist[i0] == channel.size:
        return None
    scale = np.float32(255.0) / np.float32(channel.size - hist[i0])
    cum = np.cumsum(hist).astype(np.int64) - hist[i0]
    lut = np.floor(cum.astype(np.float32) * scale + np.float32(0.5))
    lut = np.clip(lut, 0, 255).astype(np.uint8)
    lut[: i0 + 1] = 0
    return lut


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    manifest = [
        f"numpy {version('numpy')}",
        f"opencv-python-headless {version('opencv-python-headless')} (OpenCV {cv2.__version__})",
        f"seed {SEED}",
    ]
    resized, descriptors = [], []
    frames_, notes = frames()
    for k, frame in enumerate(frames_):
        path = out / f"frame-{k}.png"
        cv2.imwrite(str(path), frame)
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        assert np.array_equal(img, frame), "PNG round trip changed the frame"
        eq = cv2.merge([cv2.equalizeHist(c) for c in cv2.split(img)])
        cv2.imwrite(str(out / f"equalised-{k}.png"), eq)
        grey = cv2.cvtColor(eq, cv2.COLOR_BGR2GRAY)
        cv2.imwrite(str(out / f"grey-{k}.png"), grey)
        small = cv2.resize(grey, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
        assert small.shape == (65, 86), small.shape
        resized.append(small)
        descriptors.append(patch_normalise(small).ravel())
        ties = []
        for c, name in enumerate(("channel0", "channel1", "channel2")):
            lut = half_up_lut(img[:, :, c])
            if lut is None:
                continue
            differ = np.flatnonzero(lut[img[:, :, c]].ravel() != eq[:, :, c].ravel())
            values = sorted(set(int(v) for v in img[:, :, c].ravel()[differ]))
            if values:
                ties.append(f"{name} {values}")
        nnz = [int(np.count_nonzero(img[:, :, c])) for c in range(3)]
        manifest.append(
            f"frame {k}: non-zero {nnz}; inputs where half-up rounding differs: "
            + ("; ".join(ties) if ties else "none")
        )
        if k in (0, 1, 3, 5):
            assert ties, f"frame {k} was built to contain equalisation ties"
        if k in notes:
            assert not np.array_equal(half_up_small(img), small)
            manifest.append(f"frame {k}: half-up rounding changes the resized image ({notes[k]})")
    resized = np.stack(resized)
    descriptors = np.stack(descriptors)
    refs, queries = descriptors[:3], descriptors[3:]
    d = np.array([[np.mean(np.abs(r - q)) for q in queries] for r in refs])
    top1 = np.argmin(d, axis=0).astype(np.int64)
    np.save(out / "resized.npy", resized)
    np.save(out / "descriptors.npy", descriptors)
    np.save(out / "distances.npy", d)
    np.save(out / "top1.npy", top1)
    manifest.append(f"top1 {top1.tolist()}")
    (out / "manifest.txt").write_text("\n".join(manifest) + "\n")
    print("\n".join(manifest))


if __name__ == "__main__":
    main()
