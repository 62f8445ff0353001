"""Recordings read into event arrays equal what `fastslow decode` prints."""

import json

import numpy as np
import pytest

import fastslow


def _decode_csv(cli, path, *extra):
    text = cli("decode", path, *extra)
    lines = text.splitlines()
    assert lines[0] == "t_us,x,y,p"
    if len(lines) == 1:
        return np.zeros((0, 4), np.int64)
    return np.loadtxt(lines[1:], delimiter=",", dtype=np.int64, ndmin=2)


def _as_table(ev):
    return np.stack([ev["t_us"].astype(np.int64), ev["x"], ev["y"], ev["polarity"]], axis=1)


def test_aedat4_file_equals_decode_and_its_published_statistics(cli, data):
    path = data / "aedat4" / "davis346.aedat4"
    rec = fastslow.read_event_file(path)
    ev = rec.events
    assert rec.format == "aedat4" and ev.dtype == fastslow.EVENT_DTYPE
    want = json.loads((data / "aedat4" / "expected.json").read_text())
    want = next(iter(want.values()))
    assert len(ev) == want["n_events"]
    assert int(ev["polarity"].sum()) == want["n_on"]
    assert int(ev["t_us"][0]) == want["t_first_us"] and int(ev["t_us"][-1]) == want["t_last_us"]
    assert int(ev["x"].astype(np.int64).sum()) == want["sum_x"]
    assert np.array_equal(_as_table(ev), _decode_csv(cli, path))


def test_aedat2_written_and_read_back_equals_decode(cli, tmp_path):
    ev = fastslow.simulate(0.5, brightness="high")
    ev = ev[: 20_000]
    extra = np.zeros(1, fastslow.EVENT_DTYPE)
    extra[0] = (ev["t_us"][-1], 400, 3, 1)  # off the sensor: skipped by the writer
    path = tmp_path / "sim.aedat"
    skipped = fastslow.write_aedat2(path, np.concatenate([ev, extra]))
    assert skipped == 1
    back = fastslow.read_event_file(path)
    assert back.format == "aedat2"
    assert np.array_equal(_as_table(back.events), _as_table(ev))
    assert np.array_equal(_as_table(back.events), _decode_csv(cli, path))


def test_fastslow_recording_events_and_bias_writes_equal_decode(cli, tmp_path):
    path = tmp_path / "emu.fsrec"
    cli("record", "--out", path, "--seconds", "0.3", "--emulated")
    rec = fastslow.read_event_file(path)
    assert rec.format == "fastslow" and len(rec.events) > 0
    bias_csv = tmp_path / "bias.csv"
    table = _decode_csv(cli, path, "--bias-out", bias_csv)
    assert np.array_equal(_as_table(rec.events), table)
    lines = bias_csv.read_text().splitlines()[1:]
    want = [(int(t), name, int(word, 16)) for t, name, word in (l.split(",") for l in lines)]
    assert rec.bias_writes == want


def test_raw_bytes_need_the_raw_format_and_unknown_signatures_are_named(cli, tmp_path):
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"NOT-A-RECORDING" + bytes(64))
    with pytest.raises(fastslow.FastslowError, match=r"junk.bin: offset 0: unknown signature"):
        fastslow.read_events(junk)
    with pytest.raises(fastslow.FastslowError, match=r"format \"mp4\" is not one of"):
        fastslow.read_events(junk, format="mp4")
    with pytest.raises(fastslow.FastslowError, match="cannot open"):
        fastslow.read_events(tmp_path / "missing.aedat4")
    raw = fastslow.read_event_file(junk, format="raw")
    assert raw.format == "raw"
    assert np.array_equal(_as_table(raw.events), _decode_csv(cli, junk, "--format", "raw"))
