"""fastslow from Python: DAVIS346 event data, event frames, seed-exact VPR descriptors and
distances, the bias-aware simulator, the fast-and-slow closed loop and the live pipeline.

Events are NumPy structured arrays of :data:`EVENT_DTYPE` (16-byte records: ``t_us`` uint64
camera time in µs, ``x`` uint16 column 0..345, ``y`` uint16 row 0..259, ``polarity`` uint8,
1 = ON, 0 = OFF), the memory layout of the Rust crate's event record, so they cross into the
native code without conversion. Frames are uint8 arrays of shape (N, 260, 346, 3) in the
reference pipeline's layout (channel 0 = OFF counts, 1 = zero, 2 = ON counts). Descriptors are
float64 (N, 5590). Every long call releases the GIL; every error is a :class:`FastslowError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple, Union
import os

import numpy as np

from . import _fastslow
from ._fastslow import FastslowError, Match, Simulator as _Simulator

__all__ = [
    "EVENT_DTYPE",
    "WIDTH",
    "HEIGHT",
    "DESCRIPTOR_LEN",
    "FRAME_WINDOW_US",
    "KERNEL",
    "FastslowError",
    "EventFile",
    "read_event_file",
    "read_events",
    "write_aedat2",
    "as_events",
    "event_frames",
    "descriptors",
    "distances",
    "top1",
    "simulate",
    "Simulator",
    "ControlTrace",
    "control",
    "Pipeline",
    "Match",
]

#: The event record: camera time µs, column, row, polarity (1 = ON), 16 bytes (3 padding).
EVENT_DTYPE = np.dtype(
    {
        "names": ["t_us", "x", "y", "polarity"],
        "formats": ["<u8", "<u2", "<u2", "u1"],
        "offsets": [0, 8, 10, 12],
        "itemsize": _fastslow.EVENT_BYTES,
    }
)
#: Sensor columns (346).
WIDTH: int = _fastslow.WIDTH
#: Sensor rows (260).
HEIGHT: int = _fastslow.HEIGHT
#: Values in a seed-mode descriptor (65 × 86 = 5590).
DESCRIPTOR_LEN: int = _fastslow.DESCRIPTOR_LEN
#: The VPR pipeline's frame window, µs (66 ms).
FRAME_WINDOW_US: int = _fastslow.FRAME_WINDOW_US
#: The SIMD kernel the native code runs on this CPU ("avx2", "avx512", "wide", "scalar").
KERNEL: str = _fastslow.KERNEL

PathLike = Union[str, "os.PathLike[str]"]


def _events_view(raw: np.ndarray) -> np.ndarray:
    return raw.view(EVENT_DTYPE)


def as_events(events: np.ndarray) -> np.ndarray:
    """Returns ``events`` as a C-contiguous :data:`EVENT_DTYPE` array: the array itself when it
    already is one (no copy), otherwise a converted copy of any structured array with the
    fields ``t_us``, ``x``, ``y`` and ``polarity`` (or ``p``)."""
    events = np.asarray(events)
    if events.dtype == EVENT_DTYPE and events.ndim == 1 and events.flags.c_contiguous:
        return events
    names = events.dtype.names
    if events.ndim != 1 or names is None:
        raise FastslowError(
            f"events: need a 1-D structured array with fields t_us, x, y, polarity; "
            f"found dtype {events.dtype} and shape {events.shape}"
        )
    pol = "polarity" if "polarity" in names else "p"
    missing = [f for f in ("t_us", "x", "y", pol) if f not in names]
    if missing:
        raise FastslowError(f"events: missing field(s) {', '.join(missing)}")
    out = np.zeros(len(events), EVENT_DTYPE)
    out["t_us"] = events["t_us"]
    out["x"] = events["x"]
    out["y"] = events["y"]
    out["polarity"] = events[pol]
    return out


def _event_bytes(events: np.ndarray) -> np.ndarray:
    return as_events(events).view(np.uint8)


@dataclass
class EventFile:
    """An event file read into memory."""

    #: Events (:data:`EVENT_DTYPE`), timestamps as ``fastslow decode`` prints them.
    events: np.ndarray
    #: The format read: "fastslow", "aedat2", "aedat4" or "raw".
    format: str
    #: Bias writes of a fastslow recording: (camera time µs, bias name, 16-bit word).
    bias_writes: List[Tuple[int, str, int]] = field(default_factory=list)


def read_event_file(path: PathLike, format: str = "auto") -> EventFile:
    """Reads an event file: a fastslow raw recording (``fastslow record``), jAER AEDAT 2.0
    or DV AEDAT 4.0, detected from its first bytes (``format="auto"``; an unknown signature is
    an error), or raw bulk-endpoint bytes with ``format="raw"``. The events and their
    timestamps equal what ``fastslow decode FILE`` prints."""
    r = _fastslow.read_event_file(os.fspath(path), format)
    return EventFile(_events_view(r["events"]), r["format"], list(r["bias_writes"]))


def read_events(path: PathLike, format: str = "auto") -> np.ndarray:
    """The events of an event file (see :func:`read_event_file`)."""
    return read_event_file(path, format).events


def write_aedat2(path: PathLike, events: np.ndarray, creation_time_ms: int = 0) -> int:
    """Writes ``events`` as a jAER AEDAT 2.0 file (timestamps as their low 32 bits);
    returns how many events were skipped because their pixel lies outside the sensor."""
    return _fastslow.write_aedat2(os.fspath(path), _event_bytes(events), creation_time_ms)


def event_frames(
    events: np.ndarray,
    window_us: int = FRAME_WINDOW_US,
    *,
    offline: bool = False,
    wrap: bool = False,
    max_gap_windows: int = 1000,
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cuts ``events`` into non-overlapping ``window_us`` frames of per-polarity counts.

    Returns ``(frames, start_us, counts)``: uint8 images (N, 260, 346, 3) in the reference
    layout (channel 0 OFF counts, channel 2 ON counts), each window's start time in µs, and the
    events counted into each. By default the frames are those of the live pipeline's frame
    builder (complete windows only, the first event fixes t0, time jumps longer than
    ``max_gap_windows`` windows skipped); ``offline=True`` gives the reference pipeline's offline
    windowing (t0 = first event, the last incomplete window dropped). Counts saturate at 255, or
    wrap modulo 256 with ``wrap=True`` (as the reference's uint8 image)."""
    return _fastslow.event_frames(
        _event_bytes(events), window_us, offline, wrap, max_gap_windows
    )


def descriptors(frames: np.ndarray) -> np.ndarray:
    """Seed-mode descriptors of uint8 frames (N, 260, 346, 3) → float64 (N, 5590), or of one
    frame (260, 346, 3) → (5590,): bit for bit what ``fastslow vpr descriptors`` writes.
    A C-contiguous uint8 input is read in place."""
    a = np.ascontiguousarray(frames, dtype=np.uint8)
    if a.ndim == 3:
        return _fastslow.descriptors(a[np.newaxis])[0]
    if a.ndim != 4:
        raise FastslowError(f"frames: need shape (N, 260, 346, 3), found {a.shape}")
    return _fastslow.descriptors(a)


def distances(reference: np.ndarray, query: np.ndarray, drop_leading: int = 0) -> np.ndarray:
    """The (R, Q) float64 matrix of mean absolute differences between reference descriptors
    (R, d) and query descriptors (Q, d), as ``fastslow vpr distances`` writes it, after
    dropping the first ``drop_leading`` rows of each set (the reference pipeline drops 200).
    C-contiguous float64 inputs are read in place; values must be finite."""
    r = np.ascontiguousarray(reference, dtype=np.float64)
    q = np.ascontiguousarray(query, dtype=np.float64)
    for name, a in (("reference", r), ("query", q)):
        if a.ndim != 2:
            raise FastslowError(f"{name}: need a 2-D array (n, d), found shape {a.shape}")
    return _fastslow.distances(r, q, drop_leading)


def top1(dist: np.ndarray) -> np.ndarray:
    """Each query's best reference index (int64, (Q,)) of an (R, Q) distance matrix, the
    first on ties, as ``fastslow vpr distances --top1`` writes it."""
    d = np.asarray(dist)
    if d.ndim != 2 or d.shape[0] == 0:
        raise FastslowError(f"distances: need an (R, Q) array with R > 0, found {d.shape}")
    return np.argmin(d, axis=0).astype(np.int64)


def simulate(
    seconds: float = 3.0,
    *,
    brightness: str = "high",
    biases: str = "jaer",
    world_seed: int = 1,
    seed: int = 1,
    speed: float = 1.0,
    constant_speed: bool = False,
    route_m: float = 100.0,
) -> np.ndarray:
    """Runs the bias-aware DAVIS346 simulator along its corridor for ``seconds`` of camera time
    and returns the events (:data:`EVENT_DTYPE`), the same as ``fastslow sim --out`` writes with
    the same options. ``brightness``: "high", "medium" or "low"; ``biases``: "jaer",
    "paper-init" or "libcaer"; ``speed`` m/s; ``route_m`` metres."""
    raw = _fastslow.simulate(
        seconds, brightness, biases, world_seed, seed, speed, constant_speed, route_m
    )
    return _events_view(raw)


class Simulator:
    """The bias-aware DAVIS346 simulator on one corridor traversal, stepped by camera time.
    Keywords as for :func:`simulate`."""

    def __init__(
        self,
        *,
        brightness: str = "high",
        biases: str = "jaer",
        world_seed: int = 1,
        seed: int = 1,
        speed: float = 1.0,
        constant_speed: bool = False,
        route_m: float = 100.0,
    ) -> None:
        self._sim = _Simulator(
            brightness, biases, world_seed, seed, speed, constant_speed, route_m
        )

    def run_until(self, until_us: int) -> np.ndarray:
        """Simulates up to camera time ``until_us`` µs; returns the events produced."""
        return _events_view(self._sim.run_until(until_us))

    @property
    def now_us(self) -> int:
        """Camera time reached, µs."""
        return self._sim.now_us

    @property
    def route_end_us(self) -> int:
        """Camera time at which the traversal reaches the end of its route, µs."""
        return self._sim.route_end_us

    def position_m(self, t_us: int) -> Tuple[float, float]:
        """(distance along the route, lateral offset) in metres at camera time ``t_us``."""
        return self._sim.position_m(t_us)

    def set_bias(self, bias: str, word: int) -> None:
        """Writes a 16-bit bias word (e.g. ``"RefrBp"``), effective at once."""
        self._sim.set_bias(bias, word)

    def biases(self) -> Dict[str, int]:
        """Every bias word now, by name."""
        return self._sim.biases()

    def stats(self) -> Dict[str, int]:
        """Event counters since construction (signal, shot noise, leak, hot pixel, ...)."""
        return self._sim.stats()


@dataclass
class ControlTrace:
    """The per-window trace of a closed-loop run (one row per 300 ms window)."""

    #: Window end, camera time µs (W,).
    t_us: np.ndarray
    #: Event rate of the window, events/s (W,).
    rate_hz: np.ndarray
    #: Whether the rate was inside the controller's band (W,).
    in_band: np.ndarray
    #: Names of the bias columns: RefrBp, PrBp, PrSFBp, OnBn, OffBn, DiffBn.
    bias_names: List[str]
    #: Programmed currents (jAER's model) of those biases in amperes, (W, 6).
    bias_amperes: np.ndarray
    #: Their 16-bit bias words, (W, 6).
    bias_words: np.ndarray
    #: The controller's preset name.
    controller: str
    #: The controller's target band (low, high) in events/s, or None.
    band_hz: Optional[Tuple[float, float]]
    #: Totals: windows, in_band, fraction_in_band, control_windows, writes, rejected_writes, events.
    summary: Dict[str, float]
    #: The run's events (:data:`EVENT_DTYPE`) when asked for with ``keep_events=True``.
    events: Optional[np.ndarray] = None

    @property
    def t_s(self) -> np.ndarray:
        """Window end, camera time in seconds."""
        return self.t_us * 1e-6

    def amperes(self, bias: str) -> np.ndarray:
        """The current of one bias (by name) per window, amperes."""
        return self.bias_amperes[:, self.bias_names.index(bias)]


def control(
    controller: str = "fast-slow",
    *,
    n: Optional[int] = None,
    brightness: str = "low",
    seconds: float = 10.0,
    seed: int = 1,
    keep_events: bool = False,
) -> ControlTrace:
    """Runs a bias controller in closed loop with the simulator, exactly as ``fastslow control``
    (the camera starts at jAER's defaults; ``seed`` seeds the world and the traversal), and
    returns the per-window trace: the CSV that command prints, as arrays. ``controller``:
    fast-slow, fast-slow-code, fast-slow-robust, fast, slow, constant, n2, n5, n7, n10,
    default, rfpr, pxbw, pxth, rfpr-paper-band, pxbw-paper-band, pxth-paper-band; ``n`` sets the
    slow loop's N of the fast-and-slow presets."""
    r = _fastslow.control(controller, n, brightness, seconds, seed, keep_events)
    events = r.get("events")
    return ControlTrace(
        t_us=r["t_us"],
        rate_hz=r["rate_hz"],
        in_band=r["in_band"],
        bias_names=list(r["bias_names"]),
        bias_amperes=r["bias_amperes"],
        bias_words=r["bias_words"],
        controller=r["controller"],
        band_hz=r["band_hz"],
        summary=dict(r["summary"]),
        events=None if events is None else _events_view(events),
    )


#: The real-time pipeline on the emulated camera or a replayed event file (see its docstring).
Pipeline = _fastslow.Pipeline

__version__ = "0.1.0"
