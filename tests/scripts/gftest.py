"""Helpers of the whole-program tests: run ghostflip under mpiexec, read stats.csv."""
import argparse
import csv
import os
import shutil
import subprocess
import sys


def parse_args(extra=None):
    p = argparse.ArgumentParser()
    p.add_argument("--ghostflip", required=True)
    p.add_argument("--mpiexec", required=True)
    p.add_argument("--scenes", required=True)
    p.add_argument("--work", required=True)
    p.add_argument("--ranks", type=int, default=1)
    if extra:
        extra(p)
    return p.parse_args()


def run(args, ranks, scene, overrides, petsc=(), check=True, timeout=900):
    """Runs ghostflip; returns the CompletedProcess (stdout+stderr captured)."""
    cmd = [args.mpiexec, "-n", str(ranks), "--oversubscribe", args.ghostflip, scene] + list(overrides) + list(petsc)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    if check and r.returncode != 0:
        print(" ".join(cmd))
        print(r.stdout[-4000:])
        print(r.stderr[-4000:])
        sys.exit(f"ghostflip exited with {r.returncode}")
    return r


def fresh_dir(path):
    shutil.rmtree(path, ignore_errors=True)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    return path


def read_stats(folder):
    """The rows; the '#' line before the header (the pipeline) is skipped."""
    with open(os.path.join(folder, "stats.csv")) as f:
        return list(csv.DictReader(l for l in f if not l.startswith("#")))


class Checks:
    """Collects failures so one run reports every broken expectation."""

    def __init__(self):
        self.failed = 0
        self.passed = 0

    def check(self, ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if ok:
            self.passed += 1
        else:
            self.failed += 1

    def finish(self):
        print(f"{self.passed} passed, {self.failed} failed")
        sys.exit(1 if self.failed else 0)


def agree_within_solver_bound(c, ref, other, what, rtol):
    """Frame by frame, `other`'s stats.csv rows against `ref`'s: the same
    particles and substeps, the kinetic energy within 2 s rtol relative and
    the centre of mass within s rtol x 1 m after s substeps (solves to rtol;
    compare_ranks.py derives the bound)."""
    steps = 0
    for a, b in zip(ref, other):
        steps += int(a["substeps"])
        f = a["frame"]
        c.check(a["particles"] == b["particles"], f"{what} frame {f}: particles {b['particles']} == {a['particles']}")
        c.check(a["substeps"] == b["substeps"], f"{what} frame {f}: substeps {b['substeps']} == {a['substeps']}")
        ke_a, ke_b = float(a["kinetic_energy"]), float(b["kinetic_energy"])
        tol_ke = 2 * steps * rtol + 1e-14
        if ke_a > 0:
            c.check(abs(ke_a - ke_b) <= tol_ke * ke_a,
                    f"{what} frame {f}: KE rel diff {abs(ke_a - ke_b) / ke_a:.2e} <= {tol_ke:.1e}")
        tol_x = steps * rtol * 1.0 + 1e-14
        for k in ("com_x", "com_y", "com_z"):
            d = abs(float(a[k]) - float(b[k]))
            c.check(d <= tol_x, f"{what} frame {f}: {k} diff {d:.2e} m <= {tol_x:.1e} m")


def pvbatch(args, name, probe, argv, timeout=300):
    """Runs the ParaView script `probe` under pvbatch with `argv`; returns its stdout.

    ParaView is a build dependency (python3-paraview, whose modules ParaView's VTK
    config references), so a missing pvbatch is a failure of the set-up, not a skip."""
    if not shutil.which("pvbatch"):
        sys.exit("pvbatch not found: install python3-paraview (scripts/setup-deps installs it)")
    script = os.path.join(args.work, name)
    with open(script, "w") as f:
        f.write(probe)
    r = subprocess.run(["pvbatch", script] + [str(a) for a in argv], capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        print(r.stderr[-2000:])
    return r.stdout
