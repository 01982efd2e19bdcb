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
the cheapest preset, whose documented bound is this one.

The column's first fall has no gate to fit and an exact value: from rest,
the liquid's acceleration is g - grad p / rho with p harmonic in the column
(base a, height 2a), p = 0 on its top and released face, and no normal
acceleration at the back wall and floor. The series solution (below) has
the top at the back wall fall at 0.8902 g, so its drop is 0.8902 g t^2 / 2
+ O(t^4). The check: the top particle at the back wall (x < a/8) at 5 and
10 ms has fallen that far to within 0.5%. The budget: the O(t^4) term is
under 0.25% at 10 ms (converged runs, a/16-a/32, fall 1.0-2.2% short at
30 ms, and the term grows as t^2 relative), a/16 against a/32 differs by
0.1%; a first-order free surface (-pressure_theta_min 1: p = 0 at the air
cell's centre) falls 0.7% short, a symplectic-Euler kick from rest
(time.scheme="symplectic_euler") 33% long at 5 ms."""
import glob
import importlib.machinery
import importlib.util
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
# The column top's acceleration from rest over g (the series above), as
# the study computes it: one formula for the test, the study and the
# comparison with mantaflow.
_loader = importlib.machinery.SourceFileLoader("study", os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "scripts", "study"))
_spec = importlib.util.spec_from_loader("study", _loader)
study = importlib.util.module_from_spec(_spec)
_loader.exec_module(study)
START = study.MM_START_ACCELERATION


def front(name, overrides):
    out = gftest.fresh_dir(os.path.join(args.work, name))
    gftest.run(args, 2, os.path.join(args.scenes, "martin_moyce.toml"), [f"output.folder={out}"] + overrides)
    T, Z, top = [], [], []
    for path in sorted(glob.glob(os.path.join(out, "frame_*.h5"))):
        with h5py.File(path, "r") as h:
            t = float(h.attrs["time"])
            x = h["particles/position"][:]
        T.append(t * np.sqrt(2 * g / a))
        Z.append(float(np.max(x[:, 0])) / a)
        top.append((t, float(np.max(x[x[:, 0] < a / 8, 1]))))
    T, Z = np.array(T), np.array(Z)
    early = [(t, y) for t, y in top[1:] if t <= 0.0101]
    c.check(len(early) >= 2, f"{name}: {len(early)} frames by 10 ms for the column's first fall (expected 2 or more)")
    for t, y in early:
        fall = (top[0][1] - y) / (0.5 * START * g * t * t)
        print(f"{name}: the column top at {1000 * t:.0f} ms has fallen {fall:.4f} of 0.8902 g t^2 / 2")
        c.check(abs(fall - 1) <= 0.005, f"{name}: column top's fall at {1000 * t:.0f} ms {fall:.4f} within 0.5% of "
                "the theory's")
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
