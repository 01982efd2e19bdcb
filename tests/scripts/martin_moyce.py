"""Validation against Martin & Moyce (1952), n^2 = 2, a = 2.25 in: the surge
front of the quasi-2D dam break of scenes/martin_moyce.toml on 2 ranks against
the measured front (tests/data/, a transcription of the paper's table, with
its provenance in the file's header).

Simulations of this experiment lead it by a nearly constant time: the gate
of the experiment took time to lift (lethe, for one, shifts its simulations
by 0.175 in T for it). So the check fits that shift: the simulated front
Z(T - s), with the shift s that fits best, must match the data to an RMS of
0.11 (half the 0.222 spacing of the marks the front was read at), and s must
lie in [0, 0.35] (the gate delay: a shift, not a different speed). The same
holds for the built-in profile=draft (docs/accuracy.md: its error and cost),
the cheapest preset, whose documented bound is this one."""
import glob
import os

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
c = gftest.Checks()
a, g = 0.05715, 9.81
data = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data",
                    "mm1952_n2eq2_a2.25in_surge_front.csv")
rows = [l.split(",") for l in open(data) if l.strip() and not l.startswith("#")][1:]
Te = np.array([float(r[0]) for r in rows])
Ze = np.array([float(r[1]) for r in rows])


def front(name, overrides):
    out = gftest.fresh_dir(os.path.join(args.work, name))
    gftest.run(args, 2, os.path.join(args.scenes, "martin_moyce.toml"), [f"output.folder={out}"] + overrides)
    T, Z = [], []
    for path in sorted(glob.glob(os.path.join(out, "frame_*.h5"))):
        with h5py.File(path, "r") as h:
            T.append(float(h.attrs["time"]) * np.sqrt(2 * g / a))
            Z.append(float(np.max(h["particles/position"][:, 0])) / a)
    T, Z = np.array(T), np.array(Z)
    best = (1e9, 0.0)
    for s in np.arange(-0.5, 0.5001, 0.005):
        keep = (Te - s >= T[0]) & (Te - s <= T[-1])
        if keep.sum() < 8:
            continue
        rms = float(np.sqrt(np.mean((np.interp(Te[keep] - s, T, Z) - Ze[keep]) ** 2)))
        best = min(best, (rms, float(s)))
    rms, shift = best
    print(f"{name}: surge front: best time shift {shift:.3f} (T units), RMS {rms:.3f} (Z units) over {len(Te)} points")
    c.check(rms <= 0.11, f"{name}: surge front RMS {rms:.3f} <= 0.11 after the shift")
    c.check(0.0 <= shift <= 0.35, f"{name}: time shift {shift:.3f} in [0, 0.35]")
    c.check(Z[-1] > 3.5, f"{name}: the front has run out to Z = {Z[-1]:.2f} > 3.5 (the data's range)")


front("martin_moyce", [])
front("martin_moyce_draft", ["profile=draft"])
c.finish()
