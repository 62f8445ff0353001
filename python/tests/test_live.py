"""The live pipeline on the emulated camera: build a map, then query it, from Python."""

import itertools

import numpy as np
import pytest

import fastslow


def test_simulator_pipeline_builds_references_then_matches_against_them():
    with fastslow.Pipeline("simulator", controller="fast-slow", mode="build", top_k=3,
                           iter_timeout=60) as p:
        built = list(itertools.islice(p, 12))
        assert all(m.stored_as is not None for m in built)
        assert [m.stored_as for m in built] == list(range(12))
        starts = [m.frame_start_us for m in built]
        assert all(b > a for a, b in zip(starts, starts[1:]))
        assert p.set_mode("query")
        queries = []
        for m in p:
            if m.stored_as is None:
                queries.append(m)
            if len(queries) == 5:
                break
        stored = p.stats()["references_stored"]
        updates = p.control_updates()
        stats = p.shutdown()
    assert len(queries) == 5
    for q in queries:
        assert len(q.references) == 3 and len(set(q.references)) == 3
        assert all(0 <= r < stored for r in q.references)
        assert q.distances == sorted(q.distances)
        assert "references=" in repr(q)
    assert stats["events"] > 0 and stats["frames"] >= 17
    assert stats["references"] == stored >= 12
    assert stats["matcher_dropped_events"] == 0
    assert updates and all(u["rate_hz"] >= 0 and "RefrBp" in u["biases"] for u in updates)
    with pytest.raises(fastslow.FastslowError, match="shut down"):
        p.stats()


def test_file_pipeline_stores_the_frames_the_occupancy_rule_keeps(tmp_path):
    """A replayed AEDAT 2.0 file ends the iteration when it has been matched; every frame with
    more than 1 % of the pixels active in both polarities becomes a reference, in order."""
    ev = fastslow.simulate(1.5, brightness="high", seed=2)
    path = tmp_path / "sim.aedat"
    fastslow.write_aedat2(path, ev)
    frames, start_us, _ = fastslow.event_frames(ev)
    nnz = (frames[..., [0, 2]] > 0).reshape(len(frames), -1, 2).sum(axis=1) / (260 * 346)
    kept = start_us[(nnz > 0.01).all(axis=1)] - ev["t_us"][0]
    assert len(kept) >= 10
    p = fastslow.Pipeline("file", file=str(path), mode="build", iter_timeout=60)
    matches = list(p)
    stats = p.shutdown()
    assert stats["events"] == len(ev)
    assert stats["frames"] == len(frames)
    assert [m.stored_as for m in matches] == list(range(len(kept)))
    assert [m.frame_start_us for m in matches] == list(kept)
    assert stats["references"] == stats["references_stored"] == len(kept)


def test_pipeline_refuses_bad_settings_with_one_line_errors():
    with pytest.raises(fastslow.FastslowError, match="source \"webcam\""):
        fastslow.Pipeline("webcam")
    with pytest.raises(fastslow.FastslowError, match="needs file=PATH"):
        fastslow.Pipeline("file")
    with pytest.raises(fastslow.FastslowError, match="mode \"map\""):
        fastslow.Pipeline("synthetic", mode="map")
    with pytest.raises(fastslow.FastslowError, match="timeout"):
        fastslow.Pipeline("synthetic", iter_timeout=-1)
