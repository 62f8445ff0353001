"""Type stubs of the native module ``fastslow._fastslow`` (PyO3). Use the wrappers in
``fastslow`` rather than these functions directly: they take and return structured event
arrays; these take and return the events' raw bytes (uint8, 16 per event)."""

from typing import Any, Dict, Iterator, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

class FastslowError(ValueError):
    """Bad input (a file, an array's shape or dtype, a parameter) or a pipeline failure; the
    message is one line naming the problem."""

EVENT_BYTES: int
WIDTH: int
HEIGHT: int
DESCRIPTOR_LEN: int
FRAME_WINDOW_US: int
KERNEL: str

def read_event_file(path: str, format: str = "auto") -> Dict[str, Any]:
    """{"events": uint8 event bytes, "format": str, "bias_writes": [(t_us, name, word)]}."""

def write_aedat2(
    path: str, events: npt.NDArray[np.uint8], creation_time_ms: int = 0
) -> int:
    """Writes event bytes as AEDAT 2.0; returns the events skipped (pixel off the sensor)."""

def descriptors(frames: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
    """(N, 260, 346, 3) uint8 C-contiguous → (N, 5590) float64 seed-mode descriptors."""

def distances(
    reference: npt.NDArray[np.float64],
    query: npt.NDArray[np.float64],
    drop_leading: int = 0,
) -> npt.NDArray[np.float64]:
    """(R, d), (Q, d) float64 C-contiguous → (R, Q) mean absolute differences."""

def event_frames(
    events: npt.NDArray[np.uint8],
    window_us: int = 66000,
    offline: bool = False,
    wrap: bool = False,
    max_gap_windows: int = 1000,
) -> Tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint64], npt.NDArray[np.uint64]]:
    """Event bytes → (frames (N, 260, 346, 3) uint8, start_us (N,), counts (N,))."""

def simulate(
    seconds: float = 3.0,
    brightness: str = "high",
    biases: str = "jaer",
    world_seed: int = 1,
    seed: int = 1,
    speed: float = 1.0,
    constant_speed: bool = False,
    route_m: float = 100.0,
) -> npt.NDArray[np.uint8]:
    """The simulator's events for ``seconds`` of camera time, as event bytes."""

def control(
    controller: str = "fast-slow",
    n: Optional[int] = None,
    brightness: str = "low",
    seconds: float = 10.0,
    seed: int = 1,
    keep_events: bool = False,
) -> Dict[str, Any]:
    """The closed-loop trace: t_us, rate_hz, in_band, bias_names, bias_amperes, bias_words,
    controller, band_hz, summary (and events as event bytes with keep_events)."""

class Simulator:
    """The bias-aware DAVIS346 simulator, stepped by camera time."""

    def __init__(
        self,
        brightness: str = "high",
        biases: str = "jaer",
        world_seed: int = 1,
        seed: int = 1,
        speed: float = 1.0,
        constant_speed: bool = False,
        route_m: float = 100.0,
    ) -> None: ...
    def run_until(self, until_us: int) -> npt.NDArray[np.uint8]:
        """Simulates up to camera time ``until_us`` µs; returns the event bytes."""
    @property
    def now_us(self) -> int:
        """Camera time reached, µs."""
    @property
    def route_end_us(self) -> int:
        """Camera time at the end of the route, µs."""
    def position_m(self, t_us: int) -> Tuple[float, float]:
        """(route position, lateral offset) in metres at ``t_us``."""
    def set_bias(self, bias: str, word: int) -> None:
        """Writes one 16-bit bias word."""
    def biases(self) -> Dict[str, int]:
        """Every bias word, by name."""
    def stats(self) -> Dict[str, int]:
        """Event counters since construction."""

class Match:
    """One result of the live pipeline's matcher."""

    @property
    def frame_start_us(self) -> int:
        """Camera time of the frame's start, µs."""
    @property
    def frame_events(self) -> int:
        """Events counted into the frame."""
    @property
    def stored_as(self) -> Optional[int]:
        """Build mode: the reference index the frame was stored at; query mode: None."""
    @property
    def references(self) -> List[int]:
        """Query mode: the closest reference indices, closest first."""
    @property
    def distances(self) -> List[float]:
        """Query mode: their mean absolute differences, same order."""

class Pipeline:
    """The real-time pipeline on the emulated camera or a replayed event file; iterate for matches."""

    def __init__(
        self,
        source: str = "simulator",
        *,
        controller: str = "fast-slow",
        mode: str = "build",
        top_k: int = 1,
        max_references: int = 4000,
        realtime: bool = False,
        pinned: bool = False,
        brightness: str = "high",
        seed: int = 1,
        world_seed: int = 1,
        file: Optional[str] = None,
        synthetic_rate_hz: int = 1000000,
        iter_timeout: float = 10.0,
    ) -> None: ...
    def next_match(self, timeout: float = 1.0) -> Optional[Match]:
        """The next match result, waiting up to ``timeout`` s; None when nothing came."""
    def __iter__(self) -> Iterator[Match]: ...
    def __next__(self) -> Match: ...
    def control_updates(self) -> List[Dict[str, Any]]:
        """Controller updates queued since the last call (one per 300 ms window)."""
    def set_mode(self, mode: str) -> bool:
        """Switches the matcher to "build" or "query"."""
    def swap_controller(self, controller: str, n: Optional[int] = None) -> None:
        """Swaps the bias controller at run time."""
    @property
    def is_stopped(self) -> bool:
        """True once the pipeline has stopped by itself."""
    def stats(self) -> Dict[str, float]:
        """Every counter of the pipeline, by name."""
    def shutdown(self) -> Dict[str, float]:
        """Stops the pipeline; returns the final counters, references and elapsed_s."""
    def __enter__(self) -> "Pipeline": ...
    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool: ...
