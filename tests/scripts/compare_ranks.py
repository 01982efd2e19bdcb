"""The dam break on 1, 2 and 4 ranks: same particle count and substeps, and
the same kinetic energy and centre of mass within a tolerance set by the
pressure solver.

Each solve stops at rtol = 1e-10; another decomposition changes the
preconditioner, so each projected velocity may differ by up to rtol relative.
Errors of successive solves add: after s substeps the velocity differs by at
most s*rtol relative, the kinetic energy (quadratic) by 2*s*rtol relative, and
positions by s*rtol times the distance travelled (< the 1 m domain). The
volume correction's solve (also to rtol 1e-10) moves each particle by at most
0.25 dx a substep, so it adds at most s*rtol*0.25 dx to the positions, inside
the same bound. The advection, P2G sums and reductions add round-off only
(1e-15 per step). A rebalanced split is another decomposition, under the same
bound.

The load balancing: on 4 ranks PETSc's even split leaves two ranks without
water (max/mean 2 at frame 0); the balanced run must keep the particles' and
the liquid cells' max/mean at most 1.15 (issue target) in every frame, and
the even split (-balance 0) shows what it avoided."""
import os

import gftest

args = gftest.parse_args()
runs = {n: gftest.read_stats(os.path.join(args.work, f"dam_break_np_{n}")) for n in (1, 2, 4)}
runs["4 even"] = gftest.read_stats(os.path.join(args.work, "dam_break_np_4_even"))
rtol = 1e-10
c = gftest.Checks()
for r in runs[4]:
    for k in ("imbalance_particles", "imbalance_cells"):
        c.check(float(r[k]) <= 1.15, f"np 4 balanced frame {r['frame']}: {k} {r[k]} <= 1.15")
c.check(float(runs["4 even"][0]["imbalance_particles"]) >= 1.9,
        f"np 4 even split frame 0: imbalance_particles {runs['4 even'][0]['imbalance_particles']} >= 1.9 (two ranks dry)")
for r in runs[2]:
    c.check(float(r["imbalance_particles"]) <= 1.15, f"np 2 frame {r['frame']}: imbalance_particles {r['imbalance_particles']} <= 1.15")
for n in (2, 4, "4 even"):
    gftest.agree_within_solver_bound(c, runs[1], runs[n], f"np {n}", rtol)
c.finish()
