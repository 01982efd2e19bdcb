"""Still water 0.5 m deep for 2 s simulated on 2 ranks, at the default seed
jitter (0.1 d0): the tank stays still at every frame, and its surface flat.

Bound: a speed of 1e-3 sqrt(g h) (2.2e-3 m/s), at every frame of the run.
What moved the tank was found and removed: the jitter roughened the seeded
surface (seeding now keeps each particle's lattice coordinate across the
region's boundary), the paper's nearest-particle distance followed each
column's highest particle (the free-surface distance now averages the
particles within 2 d0), and the volume correction moved the surface while
it removed the trilinear deposit's jitter noise (+-5% per cell; its error
is smoothed and its tolerance 1.5%). Measured max speed over the run: 3.5e-2
m/s before, 1.2e-3 m/s after (0.5 of the bound: what is left is the lateral
jitter of the top layer, a second-order effect on the averaged distance);
7e-14 J of kinetic energy without jitter."""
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
speeds = [float(r["max_speed"]) for r in rows]
bound = 1e-3 * (g * 0.5) ** 0.5
worst = max(speeds)
at = rows[speeds.index(worst)]["time"]
ke = [float(r["kinetic_energy"]) for r in rows]
print(f"figure: max speed over the run {worst:.3e} m/s at t = {at} s ({worst / bound:.2f} of 1e-3 sqrt(g h)); "
      f"{speeds[-1]:.3e} m/s at 2 s; kinetic energy max {max(ke):.3e} J, {ke[-1]:.3e} J at 2 s")
c.check(worst <= bound, f"max speed at every frame {worst:.3e} <= 1e-3 sqrt(g h) = {bound:.3e} m/s")
c.check(ke[-1] <= 0.1 * max(ke), f"kinetic energy decays: {ke[-1]:.3e} J at 2 s <= a tenth of its maximum")
spread0, spread1 = t0.max() - t0.min(), t1.max() - t1.min()
print(f"figure: surface (top particle per column) spread {spread0 / d0:.3f} d0 at t=0, {spread1 / d0:.3f} d0 at 2 s; "
      f"mean height change {(t1.mean() - t0.mean()) / d0:+.3f} d0")
# Flat: seeded flat (spread 0 to round-off), the columns' top particles stay
# within a tenth of a particle spacing of each other and the mean level
# moves by less than a hundredth of one.
c.check(spread0 < 1e-9, f"seeded surface flat: spread {spread0 / d0:.2e} d0")
c.check(spread1 < 0.1 * d0, f"surface spread {spread1 / d0:.3f} d0 < 0.1 d0")
c.check(abs(t1.mean() - t0.mean()) < 0.01 * d0, "mean surface level kept within 0.01 d0")
c.finish()
