"""Runs the small dam break used by the cross-rank and reader tests: 24^3 cells,
0.1 s, frames every 0.02 s, pressure and volume correction solved to rtol 1e-10.
On 4 ranks also with the load balancing off (-balance 0): PETSc's even split
of the box, where half the ranks hold no water."""
import os

import gftest

args = gftest.parse_args()
out = gftest.fresh_dir(os.path.join(args.work, f"dam_break_np_{args.ranks}"))
gftest.run(args, args.ranks, os.path.join(args.scenes, "dam_break.toml"),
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
c.finish()
