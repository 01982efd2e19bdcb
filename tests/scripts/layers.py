"""The layering of docs/architecture.md holds in the code: every #include of
a module names only modules it may depend on (none that runs back up), MPI is
called only in decomposition/, and no header outside decomposition/ and
core/petsc.hpp pulls in <mpi.h> or PETSc."""
import os
import re
import sys

import gftest

# module -> the modules its files may include (besides its own). The order
# of the layers: core, config; grid, particles; decomposition; solids, stage;
# the physics stages; scene; sim; io; app (and main.cpp).
BELOW = {
    "core": set(),
    "config": {"core"},
    "grid": {"core"},
    "particles": {"core"},
    "decomposition": {"core", "grid", "particles"},
    "solids": {"core", "config", "grid", "particles", "decomposition"},
    "stage": {"core", "grid", "particles", "decomposition", "solids"},
    "transfer": {"core", "grid", "particles", "decomposition"},
    # The CUDA kernels' interface: plain arrays, nothing of the project's.
    "gpu": set(),
}
PHYSICS_BASE = {"core", "config", "grid", "particles", "decomposition", "solids", "stage", "transfer"}
for m in ("flip", "pressure", "sheets", "ghost_mass", "surface"):
    BELOW[m] = set(PHYSICS_BASE)
BELOW["scene"] = PHYSICS_BASE | {"flip"}
BELOW["sim"] = PHYSICS_BASE | {"flip", "pressure", "sheets", "ghost_mass", "surface", "scene"}
BELOW["io"] = BELOW["sim"] | {"sim"}
BELOW["app"] = BELOW["io"] | {"io", "gpu"}
BELOW["main"] = {"app", "core", "decomposition"}

args = gftest.parse_args()
root = os.path.dirname(args.scenes)
c = gftest.Checks()


def module_of(rel):
    parts = rel.split("/")
    if parts[0] == "decomposition":
        return "decomposition"
    if rel == "src/main.cpp":
        return "main"
    return parts[1] if parts[0] == "src" and len(parts) > 2 else None


files = []
for top in ("src", "decomposition"):
    for d, _, names in os.walk(os.path.join(root, top)):
        files += [os.path.relpath(os.path.join(d, n), root) for n in names if n.endswith((".cpp", ".hpp"))]
seen = set()
for rel in sorted(files):
    mod = module_of(rel)
    if mod is None:
        continue
    c.check(mod in BELOW, f"{rel}: module '{mod}' has a place in the layers")
    text = open(os.path.join(root, rel)).read()
    for inc in re.findall(r'#include "([^"]+)"', text):
        target = module_of(inc) if inc.startswith(("src/", "decomposition/")) else None
        if target is None or target == mod:
            continue
        ok = target in BELOW.get(mod, set())
        if not ok or (mod, target) not in seen:
            c.check(ok, f"{rel} includes {inc}: {mod} -> {target} {'allowed' if ok else 'runs back up'}")
            seen.add((mod, target))
    if mod != "decomposition":
        calls = sorted(set(re.findall(r"\bMPI_[A-Z][a-z_]+\s*\(", text)))
        c.check(not calls, f"{rel}: no MPI call outside decomposition/ {calls if calls else ''}")
    if rel.endswith(".hpp") and mod != "decomposition" and rel != "src/core/petsc.hpp":
        heavy = re.findall(r"#include <(mpi\.h|petsc\w*\.h)>", text)
        c.check(not heavy, f"{rel}: no MPI or PETSc header {heavy if heavy else ''}")
print(f"{len(files)} files, {len(seen)} module dependencies checked")
c.finish()
