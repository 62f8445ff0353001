"""The simulator and the closed loop equal what `fastslow sim` and `fastslow control` print."""

import numpy as np
import pytest

import fastslow


def test_simulate_equals_the_events_fastslow_sim_writes(cli, tmp_path):
    out = tmp_path / "ev.csv"
    cli("sim", "--seconds", "0.5", "--brightness", "medium", "--seed", "3", "--out", out)
    want = np.loadtxt(out, delimiter=",", skiprows=1, dtype=np.int64, ndmin=2)
    ev = fastslow.simulate(0.5, brightness="medium", seed=3)
    got = np.stack([ev["t_us"].astype(np.int64), ev["x"], ev["y"], ev["polarity"]], axis=1)
    assert len(got) > 1000
    assert np.array_equal(got, want)


def test_simulator_steps_and_counts_like_simulate():
    sim = fastslow.Simulator(brightness="medium", seed=3)
    parts = [sim.run_until(t) for t in (300_000, 500_000)]
    assert sim.now_us == 500_000
    ev = np.concatenate(parts)
    assert np.array_equal(ev, fastslow.simulate(0.5, brightness="medium", seed=3))
    assert sim.stats()["total_events"] == len(ev)
    pos, _ = sim.position_m(500_000)
    assert 0.0 < pos < 1.0
    word = sim.biases()["RefrBp"]
    sim.set_bias("RefrBp", word)
    with pytest.raises(fastslow.FastslowError):
        sim.set_bias("NoSuchBias", 0)
    with pytest.raises(fastslow.FastslowError, match="brightness"):
        fastslow.Simulator(brightness="dusk")


def test_control_trace_equals_the_csv_fastslow_control_prints(cli):
    text = cli("control", "--controller", "fast-slow", "--brightness", "low", "--seconds", "3")
    lines = text.splitlines()
    header = lines[0].split(",")
    rows = np.array([[float(v) for v in l.split(",")] for l in lines[1:] if not l.startswith("#")])
    summary = dict(kv.split("=") for kv in lines[-1][len("# summary "):].split())
    tr = fastslow.control("fast-slow", brightness="low", seconds=3)
    assert header[2:] == tr.bias_names
    assert len(tr.t_us) == len(rows) == 10
    assert np.array_equal(np.round(tr.t_s, 3), rows[:, 0])
    assert np.allclose(tr.rate_hz, rows[:, 1], rtol=0, atol=0.05)
    assert np.allclose(tr.bias_amperes, rows[:, 2:], rtol=1e-4, atol=0)
    assert tr.controller == summary["controller"]
    assert tr.summary["windows"] == int(summary["windows"])
    assert tr.summary["in_band"] == int(summary["in_band"])
    assert tr.summary["writes"] == int(summary["writes"])
    assert int(tr.in_band.sum()) == tr.summary["in_band"]
    assert tr.band_hz == pytest.approx((5e5, 2.5e6))
    assert tr.bias_words.dtype == np.uint16 and tr.bias_words.shape == (10, 6)
    np.testing.assert_array_equal(tr.amperes("RefrBp"), tr.bias_amperes[:, 0])


def test_control_keeps_the_events_on_request_and_refuses_bad_settings():
    tr = fastslow.control("default", brightness="high", seconds=0.6, keep_events=True)
    assert tr.events is not None and len(tr.events) == tr.summary["events"] > 0
    assert tr.summary["writes"] >= 0
    with pytest.raises(fastslow.FastslowError, match="seconds"):
        fastslow.control(seconds=0)
    with pytest.raises(fastslow.FastslowError):
        fastslow.control("no-such-controller", seconds=1)
