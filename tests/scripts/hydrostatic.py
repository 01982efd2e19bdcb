"""Still water 0.5 m deep for 2 s simulated on 2 ranks: the largest particle
speed at the end stays below 1e-3 sqrt(g h), and the free surface stays flat."""
import math
import os

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
out = gftest.fresh_dir(os.path.join(args.work, "hydrostatic"))
gftest.run(args, 2, os.path.join(args.scenes, "hydrostatic.toml"), [f"output.folder={out}"])
rows = gftest.read_stats(out)
c = gftest.Checks()
g, h, n = 9.81, 0.5, 24
dx = 1.0 / n
d0 = dx / 2
limit = 1e-3 * math.sqrt(g * h)
last = rows[-1]
c.check(abs(float(last["time"]) - 2.0) < 1e-9, f"ran to t = {last['time']}")
vmax = float(last["max_speed"])
c.check(vmax < limit, f"max speed at 2 s {vmax:.3e} m/s < 1e-3 sqrt(g h) = {limit:.3e} m/s")
print(f"figure: max speed over the run {max(float(r['max_speed']) for r in rows):.3e} m/s, at 2 s {vmax:.3e} m/s")

def surface(frame):
    with h5py.File(os.path.join(out, "frame_%05d.h5" % frame), "r") as f:
        x = f["particles/position"][:]
    col = (np.floor(x[:, 0] / dx) * n + np.floor(x[:, 2] / dx)).astype(int)
    top = np.full(n * n, -1.0)
    np.maximum.at(top, col, x[:, 1])
    return top

t0, t1 = surface(0), surface(len(rows) - 1)
spread0, spread1 = t0.max() - t0.min(), t1.max() - t1.min()
print(f"figure: surface (top particle per column) spread {spread0 / d0:.3f} d0 at t=0, {spread1 / d0:.3f} d0 at 2 s; "
      f"mean height change {(t1.mean() - t0.mean()) / d0:+.3f} d0")
# Flat: the columns' top particles stay within half a particle spacing of
# each other and the mean level moves by less than a tenth of one.
c.check(spread1 < 0.5 * d0, f"surface spread {spread1 / d0:.3f} d0 < 0.5 d0")
c.check(abs(t1.mean() - t0.mean()) < 0.1 * d0, "mean surface level kept within 0.1 d0")
c.finish()
