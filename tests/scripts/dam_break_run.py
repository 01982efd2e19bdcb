"""Runs the small dam break used by the cross-rank and reader tests: 24^3 cells,
0.1 s, frames every 0.02 s, pressure and volume correction solved to rtol 1e-10.
On 4 ranks also with the load balancing off (-balance 0): PETSc's even split
of the box, where half the ranks hold no water."""
import os
import re

import gftest

args = gftest.parse_args()
out = gftest.fresh_dir(os.path.join(args.work, f"dam_break_np_{args.ranks}"))
run = gftest.run(args, args.ranks, os.path.join(args.scenes, "dam_break.toml"),
           [f"output.folder={out}", "effects=[]", "domain.cells=[24,24,24]", "time.end=0.1", "time.fps=50"],
           ["-pressure_ksp_rtol", "1e-10", "-volume_ksp_rtol", "1e-10"])
rows = gftest.read_stats(out)
c = gftest.Checks()
if args.ranks == 4:
    even = gftest.fresh_dir(os.path.join(args.work, "dam_break_np_4_even"))
    gftest.run(args, 4, os.path.join(args.scenes, "dam_break.toml"),
               [f"output.folder={even}", "effects=[]", "domain.cells=[24,24,24]", "time.end=0.1", "time.fps=50"],
               ["-pressure_ksp_rtol", "1e-10", "-volume_ksp_rtol", "1e-10", "-balance", "0"])
    c.check(len(gftest.read_stats(even)) == 6, "without balancing: 6 stats rows")
c.check(len(rows) == 6, f"6 stats rows (frame 0..5), got {len(rows)}")
m0 = float(rows[0]["total_mass"])
for r in rows:
    # Masses are never changed; sums differ by order only (a few ulps).
    c.check(abs(float(r["total_mass"]) - m0) <= 1e-14 * m0, f"frame {r['frame']}: total mass {r['total_mass']} == {m0}")
c.check(float(rows[-1]["kinetic_energy"]) > 0, "the column falls")
# The memory lines: the ranks' peak resident sets summed, and their
# proportional sets (shared pages counted once). A proportional set is at
# most the resident set, which is at most its peak; each further rank shares
# the libraries' code, about 50 MB of clean pages (docs/performance.md), so
# 20 MiB per further rank is a safe lower bound on the difference.
peak = re.search(r"peak memory: ([0-9.]+) MiB", run.stdout)
shared = re.search(r"shared pages counted once: ([0-9.]+) MiB", run.stdout)
c.check(peak is not None and shared is not None, "the run's last lines give both memory figures")
if peak and shared:
    p, s = float(peak.group(1)), float(shared.group(1))
    c.check(0 < s <= p - 20 * (args.ranks - 1), f"proportional {s} MiB > 0 and <= peak {p} - 20 x {args.ranks - 1}")
c.finish()
