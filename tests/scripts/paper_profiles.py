"""profile=paper gives each scene the paper's sizes (Table 2): the FLIP grid
and the particle count within 3% (seeding is per cell, so a fluid region's
faces round to the particle lattice: at 8 particles per cell a 0.1 m deep
pool at 100^3 moves by up to one layer in 20), and the surface grid factor.
Each run seeds and takes one substep without output."""
import os
import re

import gftest

# scene: (FLIP cells per axis, particles, surface factor) of Table 2.
TABLE2 = {"dam_break": (128, 1802626, 2), "sphere_drop": (128, 843512, 2), "cliff_fall": (100, 498143, 3),
          "stirring_box": (180, 3079593, 1)}
args = gftest.parse_args()
c = gftest.Checks()
for name, (cells, count, factor) in TABLE2.items():
    out = gftest.fresh_dir(os.path.join(args.work, "paper_" + name))
    r = gftest.run(args, 1, os.path.join(args.scenes, name + ".toml"),
                   ["profile=paper", f"output.folder={out}", "output.frames=false", "time.max_steps=1"])
    grid = re.search(r"grid (\d+)x(\d+)x(\d+)", r.stdout).groups()
    n = int(re.search(r"(\d+) particles,", r.stdout).group(1))
    f = int(re.search(r"per frame: surface \(factor (\d+)", r.stdout).group(1))
    c.check(grid == (str(cells),) * 3, f"{name}: grid {'x'.join(grid)} == {cells}^3")
    c.check(abs(n - count) <= 0.03 * count, f"{name}: {n} particles within 3% of {count} ({(n - count) / count:+.1%})")
    c.check(f == factor, f"{name}: surface factor {f} == {factor}")
c.finish()
