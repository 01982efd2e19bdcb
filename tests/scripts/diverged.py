"""A pressure solve that does not converge stops the run with exit status 3 and
a message naming the step, the iterations and the reason; the frames written
before it stay intact and readable."""
import glob
import os

import h5py

import gftest

args = gftest.parse_args()
out = gftest.fresh_dir(os.path.join(args.work, "diverged"))
scene = os.path.join(args.scenes, "dam_break.toml")
# One CG iteration cannot reach rtol 1e-12: the first solve ends DIVERGED_ITS,
# after frame 0 (the initial state) was written.
r = gftest.run(args, 2, scene, [f"output.folder={out}", "effects=[]", "domain.cells=[16,16,16]", "time.end=0.2", "time.fps=100"],
               ["-pressure_ksp_max_it", "1", "-pressure_ksp_rtol", "1e-12"], check=False)
c = gftest.Checks()
c.check(r.returncode == 3, f"exit status 3 (got {r.returncode})")
c.check("step 1 " in r.stderr and "DIVERGED_ITS" in r.stderr and "after 1 iterations" in r.stderr,
        f"message names step, iterations and reason: {r.stderr.strip()[:300]!r}")
frames = sorted(glob.glob(os.path.join(out, "frame_*.h5")))
c.check(len(frames) >= 1, f"the initial frame is there ({len(frames)} frames)")
c.check(not glob.glob(os.path.join(out, "*.tmp")), "no half-written files")
for f in frames:
    with h5py.File(f, "r") as h:
        c.check(h["particles/position"].shape[0] > 0, f"{os.path.basename(f)} readable")
c.finish()
