"""Every documented pressure preconditioner runs (-pressure_pc_type mfmg,
the default, jacobi, bjacobi, gamg, hypre, mg) on 2 ranks and gives the same flow: each solve stops
at rtol 1e-9, so after s substeps the kinetic energies agree to 2*s*1e-9
relative (see compare_ranks.py for the argument)."""
import os

import gftest

args = gftest.parse_args()
scene = os.path.join(args.scenes, "dam_break.toml")
c = gftest.Checks()
ke = {}
for pc in ("bjacobi", "mfmg", "jacobi", "gamg", "hypre", "mg"):
    out = gftest.fresh_dir(os.path.join(args.work, f"pc_{pc}"))
    r = gftest.run(args, 2, scene, [f"output.folder={out}", "effects=[]", "domain.cells=[16,16,16]", "time.end=0.1", "time.fps=10",
                                    "output.frames=false"],
                   ["-pressure_pc_type", pc, "-pressure_ksp_rtol", "1e-9", "-pressure_ksp_max_it", "5000"], check=False)
    c.check(r.returncode == 0, f"{pc}: exit status {r.returncode}")
    if r.returncode == 0:
        rows = gftest.read_stats(out)
        ke[pc] = (float(rows[-1]["kinetic_energy"]), sum(int(x["substeps"]) for x in rows))
ref, steps = ke.get("bjacobi", (None, 0))
c.check(ref is not None, "bjacobi (the reference) ran")
for pc, (k, s) in ke.items():
    if pc == "bjacobi":
        continue
    tol = 2 * s * 1e-9
    c.check(ref is not None and abs(k - ref) <= tol * ref, f"{pc}: KE {k:.12g} vs bjacobi {ref:.12g} (rel tol {tol:.1e})")
c.finish()
