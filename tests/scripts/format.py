"""Every C++ file of the project is formatted by its .clang-format: fails on
the first file clang-format would change, naming each (fix: clang-format -i
FILE)."""
import os
import shutil
import subprocess
import sys

import gftest

args = gftest.parse_args()
root = os.path.dirname(args.scenes)
exe = shutil.which("clang-format")
if not exe:
    sys.exit("clang-format not found: install clang-format (scripts/setup-deps installs it)")
files = []
for top in ("src", "decomposition", "tests"):
    for d, _, names in os.walk(os.path.join(root, top)):
        files += [os.path.join(d, n) for n in names if n.endswith((".cpp", ".hpp", ".cu", ".cuh"))]
c = gftest.Checks()
bad = []
for f in sorted(files):
    r = subprocess.run([exe, "--dry-run", "-Werror", f"--style=file:{os.path.join(root, '.clang-format')}", f],
                       capture_output=True, text=True)
    if r.returncode != 0:
        bad.append(os.path.relpath(f, root))
c.check(not bad, f"{len(files)} files formatted by .clang-format; unformatted: {bad}")
c.finish()
