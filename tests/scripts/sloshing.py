"""Linear sloshing (scripts/study's case): a 1 m tank 0.5 m deep, the first
mode started from its linear velocity field at a/L = 0.005, at 16, 20 and 24
cells across on 1 rank each (and 64, below). The period against linear theory
(T1 = 1.1818 s, ../shared/validation/sloshing_linear_theory_examples.csv)
must converge in dx at an observed order of at least 0.8 (the issue's
target: first order, less 0.2 for the fit over three points), and each finer
grid must be closer than the coarser one. Measured: 3.71, 2.40 and 1.71%,
order 1.9. Gravity 5% too strong in the forces stage fails it (1.2, 0.06,
0.7%: not monotone; tried). And the issue's target: at 64 cells the period
within 1% of T1 (measured 0.04%; 4.6% when a cell holding a particle was
always liquid, so that the crest's surface could not lie below a cell
centre: liquid_distance's second pass; 6.5% without it but with the wider
fallback kernel)."""
import importlib.machinery
import importlib.util
import os
import subprocess


import gftest

args = gftest.parse_args()
c = gftest.Checks()
root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
loader = importlib.machinery.SourceFileLoader("study", os.path.join(root, "scripts", "study"))
spec = importlib.util.spec_from_loader("study", loader)
study = importlib.util.module_from_spec(spec)
loader.exec_module(study)
work = os.path.join(args.work, "sloshing")
os.makedirs(work, exist_ok=True)
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
procs, errs, ns = [], [], (16, 20, 24)
for n in (64,) + ns:  # the longest first
    scene = os.path.join(work, f"slosh_{n}.toml")
    with open(scene, "w") as f:
        f.write(study.slosh_text(n))
    out = gftest.fresh_dir(os.path.join(work, f"out_{n}"))
    procs.append((n, out, subprocess.Popen([args.mpiexec, "-n", "1", args.ghostflip, scene, f"output.folder={out}"],
                                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)))
for n, out, p in procs:
    _, err = p.communicate(timeout=600)
    c.check(p.returncode == 0, f"{n} cells: exit 0 {err.strip()[-200:]!r}")

    class R:
        folder = out
    m = study.slosh_measure(R)
    print(f"figure: {n} cells across: period {m['period_s']:.5f} s, error {m['period_error']:.4f}, "
          f"decay per period {m['decay_per_period']:.4f}")
    if n == 64:
        c.check(m["period_error"] < 0.01, f"64 cells: period error {m['period_error']:.4f} < 0.01")
    else:
        errs.append(m["period_error"])
p, _ = study.order([1 / n for n in ns], errs)
c.check(p >= 0.8, f"observed order of the period in dx {p:.2f} >= 0.8")
c.check(all(b < a for a, b in zip(errs, errs[1:])), f"each finer grid closer to T1 ({[round(e, 4) for e in errs]})")
c.finish()
