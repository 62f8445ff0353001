"""fastslow from Python, end to end on the simulated DAVIS346:

1. the fast-and-slow controller in closed loop in the dark (the per-window trace as arrays);
2. offline place recognition: two traversals of one corridor → 66 ms event frames → seed
   descriptors → distance matrix → Recall@1 against the simulator's ground truth;
3. the live pipeline on the emulated camera: build a map, then iterate over live matches.

    python python/examples/quickstart.py [--seconds 12]
"""

import argparse
import itertools

import numpy as np

import fastslow


def traversal(seed, seconds):
    """Descriptors of one simulated traversal and the route position of each frame (m)."""
    sim = fastslow.Simulator(brightness="high", seed=seed)
    events = sim.run_until(int(seconds * 1e6))
    frames, start_us, _ = fastslow.event_frames(events)
    mid_us = start_us + fastslow.FRAME_WINDOW_US // 2
    position = np.array([sim.position_m(int(t))[0] for t in mid_us])
    return fastslow.descriptors(frames), position


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=12.0, help="camera time per traversal")
    args = ap.parse_args()

    trace = fastslow.control("fast-slow", brightness="low", seconds=6)
    print(f"1. closed loop, {trace.controller}, low light: {trace.summary['windows']} windows, "
          f"{trace.summary['in_band']} in the band {trace.band_hz}, "
          f"{trace.summary['writes']} bias writes")
    for t, rate, refr in list(zip(trace.t_s, trace.rate_hz, trace.amperes("RefrBp")))[::4]:
        print(f"   t={t:4.1f} s  rate={rate:10.0f} ev/s  RefrBp={refr:.2e} A")

    ref, ref_pos = traversal(seed=1, seconds=args.seconds)
    qry, qry_pos = traversal(seed=2, seconds=args.seconds)
    d = fastslow.distances(ref, qry)
    best = fastslow.top1(d)
    tolerance_m = 2.0
    correct = np.abs(ref_pos[best] - qry_pos) < tolerance_m
    chance = np.mean(np.abs(ref_pos[:, None] - qry_pos[None, :]) < tolerance_m)
    print(f"2. offline VPR: {len(ref)} references, {len(qry)} queries, "
          f"Recall@1 {correct.mean():.2f} within {tolerance_m} m (chance {chance:.2f})")

    with fastslow.Pipeline("simulator", mode="build", top_k=1) as live:
        built = list(itertools.islice(live, 40))
        live.set_mode("query")
        print(f"3. live pipeline: {len(built)} references built; live matches:")
        shown = 0
        for m in live:
            if m.stored_as is None:
                print(f"   frame at {m.frame_start_us / 1e6:6.3f} s → reference "
                      f"{m.references[0]} (distance {m.distances[0]:.3f})")
                shown += 1
            if shown == 5:
                break
        print(f"   counters: {live.stats()['events']} events, "
              f"{live.stats()['matcher_dropped_events']} dropped by the matcher")


if __name__ == "__main__":
    main()
