"""Still water 0.5 m deep for 2 s simulated on 2 ranks, at the default seed
jitter (0.1 d0): the liquid moves only as its seeded surface relaxes, and the
free surface stays flat.

The jitter leaves each column's top particle up to 0.1 d0 above or below the
face, a surface perturbation eta with potential energy 1/2 rho g sum eta^2 A
over the columns. That is all the energy a still tank has to give: the
kinetic energy over the whole run stays below it (measured: a maximum of 0.2
of it at 0.2 s, at jitter 0.05 and 0.1 alike, so the motion scales with the
perturbation; 7e-14 J without jitter), and decays (below a tenth of its
maximum at 2 s; measured 0.02)."""
import os

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
out = gftest.fresh_dir(os.path.join(args.work, "hydrostatic"))
gftest.run(args, 2, os.path.join(args.scenes, "hydrostatic.toml"), [f"output.folder={out}"])
rows = gftest.read_stats(out)
c = gftest.Checks()
g, rho, n = 9.81, 1000.0, 24
dx = 1.0 / n
d0 = dx / 2
last = rows[-1]
c.check(abs(float(last["time"]) - 2.0) < 1e-9, f"ran to t = {last['time']}")


def surface(frame):
    """The top particle of each column of particles (d0 x d0), by height."""
    with h5py.File(os.path.join(out, "frame_%05d.h5" % frame), "r") as f:
        x = f["particles/position"][:]
    m = 2 * n
    col = (np.floor(x[:, 0] / d0) * m + np.floor(x[:, 2] / d0)).astype(int)
    top = np.full(m * m, -1.0)
    np.maximum.at(top, col, x[:, 1])
    return top


t0, t1 = surface(0), surface(len(rows) - 1)
eta = t0 - t0.mean()
pe = 0.5 * rho * g * float(np.sum(eta ** 2)) * d0 * d0
ke = [float(r["kinetic_energy"]) for r in rows]
k_max = max(ke)
print(f"figure: surface perturbation energy {pe:.3e} J; kinetic energy max {k_max:.3e} J "
      f"({k_max / pe:.3f} of it) at t = {rows[ke.index(k_max)]['time']} s, {ke[-1]:.3e} J at 2 s; "
      f"max speed over the run {max(float(r['max_speed']) for r in rows):.3e} m/s")
c.check(pe > 0, "the default jitter perturbs the seeded surface")
c.check(k_max <= pe, f"kinetic energy at every frame <= the surface perturbation's energy ({k_max:.3e} <= {pe:.3e} J)")
c.check(ke[-1] <= 0.1 * k_max, f"kinetic energy decays: {ke[-1]:.3e} J at 2 s <= a tenth of its maximum")
spread0, spread1 = t0.max() - t0.min(), t1.max() - t1.min()
print(f"figure: surface (top particle per column) spread {spread0 / d0:.3f} d0 at t=0, {spread1 / d0:.3f} d0 at 2 s; "
      f"mean height change {(t1.mean() - t0.mean()) / d0:+.3f} d0")
# Flat: the columns' top particles stay within half a particle spacing of
# each other and the mean level moves by less than a tenth of one.
c.check(spread1 < 0.5 * d0, f"surface spread {spread1 / d0:.3f} d0 < 0.5 d0")
c.check(abs(t1.mean() - t0.mean()) < 0.1 * d0, "mean surface level kept within 0.1 d0")
c.finish()
