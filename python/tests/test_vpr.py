"""Seed descriptors, distances and event frames against the CLI and against their definitions."""

import threading
import time
import zlib

import numpy as np
import pytest

import fastslow


@pytest.fixture(scope="module")
def frames():
    """Frames of every kind the descriptor must handle: simulated corridor frames, random
    counts over the full uint8 range (with a nonzero unused channel), an empty frame and a
    saturated one."""
    ev = fastslow.simulate(1.0, brightness="high")
    sim, _, _ = fastslow.event_frames(ev)
    rng = np.random.default_rng(7)
    noise = rng.integers(0, 256, size=(3, 260, 346, 3), dtype=np.uint8)
    sparse = (rng.random((2, 260, 346, 3)) < 0.02).astype(np.uint8) * rng.integers(
        1, 6, size=(2, 260, 346, 3), dtype=np.uint8
    )
    sparse[:, :, :, 1] = 0
    edge = np.zeros((2, 260, 346, 3), np.uint8)
    edge[1] = 255
    out = np.concatenate([sim, noise, sparse, edge])
    assert len(sim) >= 10 and sim[..., 2].any() and sim[..., 0].any()
    return out


def test_descriptors_equal_what_the_cli_writes_bit_for_bit(cli, frames, tmp_path):
    np.save(tmp_path / "frames.npy", frames)
    cli("vpr", "descriptors", "--frames", tmp_path / "frames.npy", "--out", tmp_path / "d.npy")
    want = np.load(tmp_path / "d.npy")
    got = fastslow.descriptors(frames)
    assert got.dtype == np.float64 and got.shape == (len(frames), fastslow.DESCRIPTOR_LEN)
    assert got.tobytes() == want.tobytes()


def test_distances_and_top1_equal_what_the_cli_writes_bit_for_bit(cli, frames, tmp_path):
    d = fastslow.descriptors(frames)
    ref, qry = d[::2].copy(), d[1::2].copy()
    np.save(tmp_path / "r.npy", ref)
    np.save(tmp_path / "q.npy", qry)
    for drop in (0, 2):
        cli(
            "vpr", "distances", "--reference", tmp_path / "r.npy", "--query", tmp_path / "q.npy",
            "--out", tmp_path / "D.npy", "--top1", tmp_path / "t.npy", "--drop-leading", drop,
        )
        got = fastslow.distances(ref, qry, drop_leading=drop)
        assert got.shape == (len(ref) - drop, len(qry) - drop)
        assert got.tobytes() == np.load(tmp_path / "D.npy").tobytes()
        assert np.array_equal(fastslow.top1(got), np.load(tmp_path / "t.npy"))


def _read_png_bgr(path):
    """A minimal PNG reader for the committed 8-bit RGB fixtures (no PIL needed); returns
    the OpenCV (B, G, R) array that `cv2.imwrite` was given."""
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    at, idat, ihdr = 8, b"", None
    while at < len(raw):
        n = int.from_bytes(raw[at:at + 4], "big")
        kind, body = raw[at + 4:at + 8], raw[at + 8:at + 8 + n]
        if kind == b"IHDR":
            ihdr = body
        elif kind == b"IDAT":
            idat += body
        at += 12 + n
    w, h = int.from_bytes(ihdr[0:4], "big"), int.from_bytes(ihdr[4:8], "big")
    assert ihdr[8:13] == bytes([8, 2, 0, 0, 0]), "8-bit RGB, not interlaced"
    data = zlib.decompress(idat)
    stride, bpp = 3 * w, 3
    out = np.zeros((h, stride), np.int32)
    prev = np.zeros(stride, np.int32)
    for y in range(h):
        f = data[y * (stride + 1)]
        line = np.frombuffer(data, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, np.int32)
        for x in range(stride):
            a = cur[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 0:
                pred = 0
            elif f == 1:
                pred = a
            elif f == 2:
                pred = b
            elif f == 3:
                pred = (a + b) // 2
            else:
                p_ = a + b - c
                pa, pb, pc = abs(p_ - a), abs(p_ - b), abs(p_ - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (line[x] + pred) & 0xFF
        out[y], prev = cur, cur
    rgb = out.reshape(h, w, 3).astype(np.uint8)
    return np.ascontiguousarray(rgb[:, :, ::-1])


def test_descriptors_equal_the_opencv_numpy_reference_bit_for_bit(data):
    """The committed oracle: OpenCV's and numpy's own descriptors of six frames with rounding
    ties, and the distances and top-1 between them."""
    fx = data / "reference-fixtures"
    frames = np.stack([_read_png_bgr(fx / f"frame-{k}.png") for k in range(6)])
    want = np.load(fx / "descriptors.npy")
    got = fastslow.descriptors(frames)
    assert got.tobytes() == want.tobytes()
    dist = fastslow.distances(got[:3], got[3:])
    assert np.max(np.abs(dist - np.load(fx / "distances.npy"))) < 1e-12
    assert np.array_equal(fastslow.top1(dist), np.load(fx / "top1.npy"))


def test_one_frame_and_non_contiguous_inputs_give_the_same_numbers(frames):
    d = fastslow.descriptors(frames)
    assert np.array_equal(fastslow.descriptors(frames[3]), d[3])
    assert np.array_equal(fastslow.descriptors(frames[::3]), d[::3])
    full = fastslow.distances(d, d)
    assert np.array_equal(fastslow.distances(d[::2], d[1::2]), full[::2, 1::2])
    assert np.array_equal(fastslow.distances(d.astype(np.float32), d[:2]),
                          fastslow.distances(d.astype(np.float32).astype(np.float64), d[:2]))
    # The definition: mean absolute difference over the descriptor's values.
    r, q = d[4], d[9]
    assert full[4, 9] == pytest.approx(np.mean(np.abs(r - q)), rel=1e-13)


def test_bad_inputs_raise_one_line_errors_naming_the_problem(frames):
    with pytest.raises(fastslow.FastslowError, match=r"shape \(N, 260, 346, 3\)"):
        fastslow.descriptors(np.zeros((2, 260, 345, 3), np.uint8))
    d = fastslow.descriptors(frames[:3])
    with pytest.raises(fastslow.FastslowError, match="5590 values, query descriptors 10"):
        fastslow.distances(d, np.zeros((2, 10)))
    bad = d.copy()
    bad[1, 17] = np.nan
    with pytest.raises(fastslow.FastslowError, match="query: row 1 column 17: .* not finite"):
        fastslow.distances(d, bad)
    with pytest.raises(fastslow.FastslowError, match="drop_leading 3 leaves no reference"):
        fastslow.distances(d, d, drop_leading=3)
    with pytest.raises(fastslow.FastslowError, match="2-D"):
        fastslow.distances(d[0], d)
    for e in (fastslow.FastslowError("x"),):
        assert isinstance(e, ValueError)


def _events(rows):
    ev = np.zeros(len(rows), fastslow.EVENT_DTYPE)
    for i, (t, x, y, p) in enumerate(rows):
        ev[i] = (t, x, y, p)
    return ev


def test_event_frames_count_each_polarity_per_66_ms_window():
    ev = _events([
        (1000, 3, 2, 1), (1000, 3, 2, 1), (2000, 345, 259, 0),
        (67_000, 0, 0, 0),            # window 1 (t0 = 1000)
        (200_000, 10, 10, 1),         # window 3; window 2 is empty
        (400, 4, 4, 1),               # late: dropped by the online builder
    ])
    frames, start, counts = fastslow.event_frames(ev)
    # Online: the windows an event proved complete (0, 1, 2); window 3 is still open.
    assert frames.shape == (3, 260, 346, 3)
    assert list(start) == [1000, 67_000, 133_000]
    assert list(counts) == [3, 1, 0]
    assert frames[0, 2, 3, 2] == 2 and frames[0, 259, 345, 0] == 1
    assert frames[0].sum() == 3 and frames[..., 1].sum() == 0
    assert frames[1, 0, 0, 0] == 1 and frames[2].sum() == 0
    off, _, _ = fastslow.event_frames(ev[:5], offline=True)
    assert off.shape[0] == 3 and np.array_equal(off[:2], frames[:2])


def test_event_frames_saturate_or_wrap_and_reject_bad_events():
    ev = _events([(t, 5, 5, 1) for t in range(300)] + [(70_000, 0, 0, 0)])
    sat, _, _ = fastslow.event_frames(ev)
    wrap, _, _ = fastslow.event_frames(ev, wrap=True)
    assert sat[0, 5, 5, 2] == 255 and wrap[0, 5, 5, 2] == 300 - 256
    bad = ev.copy()
    bad["polarity"][7] = 2
    with pytest.raises(fastslow.FastslowError, match="event 7: polarity 2"):
        fastslow.event_frames(bad)
    # Any structured array with the four fields is converted.
    loose = np.zeros(2, [("t_us", "<i8"), ("x", "<i4"), ("y", "<i4"), ("p", "u1")])
    loose["t_us"] = [0, 70_000]
    f, _, c = fastslow.event_frames(loose)
    assert f.shape[0] == 1 and c[0] == 1
    with pytest.raises(fastslow.FastslowError, match="missing field"):
        fastslow.event_frames(np.zeros(2, [("t_us", "<u8")]))


def test_long_calls_release_the_gil():
    """While one thread is inside a single long `distances` call, another keeps running."""
    rng = np.random.default_rng(3)
    d = rng.standard_normal((400, fastslow.DESCRIPTOR_LEN))
    done = threading.Event()
    took = []

    def work():
        t0 = time.perf_counter()
        fastslow.distances(d, d)
        took.append(time.perf_counter() - t0)
        done.set()

    t = threading.Thread(target=work)
    ticks = 0
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    # Holding the GIL for the call would stall this loop until the call returned.
    assert took[0] > 0.05, "the call was too short to tell"
    assert ticks >= 10, f"{ticks} ticks during a {took[0]:.2f} s call"
