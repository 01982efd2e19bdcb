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
for a, b in zip(runs[1][0], runs[4][0]):
    c.check(a["time"] == b["time"], f"frame {a['frame']}: time {b['time']} == {a['time']}")
gftest.agree_within_solver_bound(c, runs[1][0], runs[4][0], "np 4 rebalanced", 1e-10)
c.check(len(runs[1][0]) == len(runs[4][0]) == 13, f"13 frames each ({len(runs[1][0])}, {len(runs[4][0])})")
c.finish()
