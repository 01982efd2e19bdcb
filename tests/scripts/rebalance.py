"""Rebalancing during a run: the cliff fall (water running off a solid
ledge, so the water's place over the ranks changes) at 24^3 on 4 ranks with
-balance_threshold 1 (a new split whenever it is 5% better than the ranks'
load), against the same scene on 1 rank. The 4-rank run must move its split
after frames (not only at start), keep every particle, take the same
substeps, and agree with the 1-rank run within the bound of
compare_ranks.py (solves to rtol 1e-10: kinetic energy 2 s rtol relative,
centre of mass s rtol x 1 m after s substeps): a move changes the
decomposition and nothing else."""
import os
import re

import gftest

args = gftest.parse_args()
c = gftest.Checks()
scene = os.path.join(args.scenes, "cliff_fall.toml")
common = ["effects=[]", "domain.cells=[24,24,24]", "time.end=0.4", "time.fps=30"]
petsc = ["-pressure_ksp_rtol", "1e-10", "-volume_ksp_rtol", "1e-10"]
runs = {}
for n in (1, 4):
    out = gftest.fresh_dir(os.path.join(args.work, f"rebalance_np_{n}"))
    r = gftest.run(args, n, scene, common + [f"output.folder={out}"], petsc + ["-balance_threshold", "1"])
    runs[n] = (gftest.read_stats(out), r.stdout)
moves = re.findall(r"rebalanced after frame (\d+)", runs[4][1])
c.check(len(moves) >= 1, f"4 ranks: the split moves during the run (after frames {moves})")
rtol = 1e-10
steps = 0
for a, b in zip(runs[1][0], runs[4][0]):
    f = a["frame"]
    steps += int(a["substeps"])
    c.check(a["particles"] == b["particles"], f"frame {f}: particles {b['particles']} == {a['particles']}")
    c.check(a["substeps"] == b["substeps"], f"frame {f}: substeps {b['substeps']} == {a['substeps']}")
    c.check(a["time"] == b["time"], f"frame {f}: time {b['time']} == {a['time']}")
    ke_a, ke_b = float(a["kinetic_energy"]), float(b["kinetic_energy"])
    tol_ke = 2 * steps * rtol + 1e-14
    if ke_a > 0:
        c.check(abs(ke_a - ke_b) <= tol_ke * ke_a, f"frame {f}: KE rel diff {abs(ke_a - ke_b) / ke_a:.2e} <= {tol_ke:.1e}")
    tol_x = steps * rtol * 1.0 + 1e-14
    for k in ("com_x", "com_y", "com_z"):
        d = abs(float(a[k]) - float(b[k]))
        c.check(d <= tol_x, f"frame {f}: {k} diff {d:.2e} m <= {tol_x:.1e} m")
c.check(len(runs[1][0]) == len(runs[4][0]) == 13, f"13 frames each ({len(runs[1][0])}, {len(runs[4][0])})")
c.finish()
