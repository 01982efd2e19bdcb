"""scripts/slurm/ghostflip.sbatch submitted with sbatch to a one-node Slurm
that this test starts (slurmctld and slurmd as root, a generated slurm.conf
under a temporary folder, munged as user munge): the job runs the small dam
break on 2 tasks (Open MPI takes them from Slurm) and writes its frames and
checkpoints; submitted again with a later time.end it goes on from the
newest checkpoint; and a SIGTERM to the batch shell (what --signal=B:TERM@120
sends before the time limit) ends the job with a checkpoint and exit 4.

Exits 77 (skipped, with the reason) where Slurm cannot start here: not
root, the Debian packages slurm-wlm and munge missing, or the daemons not
coming up."""
import glob
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import gftest

args = gftest.parse_args()
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SBATCH = os.path.join(ROOT, "scripts", "slurm", "ghostflip.sbatch")


def skip(why):
    print(f"SKIPPED: {why}")
    sys.exit(77)


if os.geteuid() != 0:
    skip("not root: this test starts slurmctld and slurmd itself")
for tool in ("slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sinfo", "munged", "munge"):
    if not shutil.which(tool):
        skip(f"{tool} is missing (Debian packages slurm-wlm and munge; scripts/setup-deps installs them)")

work = tempfile.mkdtemp(prefix="gfslurm.")
host = socket.gethostname().split(".")[0]


def free_port():
    with socket.socket() as s:
        s.bind(("", 0))
        return s.getsockname()[1]


conf = os.path.join(work, "slurm.conf")
for d in ("state", "spool"):
    os.makedirs(os.path.join(work, d))
with open(conf, "w") as f:
    f.write(f"""ClusterName=gftest
SlurmctldHost={host}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation={work}/state
SlurmdSpoolDir={work}/spool
SlurmctldPidFile={work}/slurmctld.pid
SlurmdPidFile={work}/slurmd.pid
SlurmctldLogFile={work}/slurmctld.log
SlurmdLogFile={work}/slurmd.log
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
NodeName={host} CPUs=2 State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP
""")
env = dict(os.environ, SLURM_CONF=conf)
started = []  # pid files of what this test started


def sh(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, env=env, **kw)


def stop():
    for pidfile in started:
        try:
            with open(pidfile) as f:
                os.kill(int(f.read().split()[0]), signal.SIGTERM)
        except (OSError, ValueError):
            pass
    time.sleep(1)


c = gftest.Checks()
try:
    # munged: one may already run (a node's own); else start it as user munge.
    if sh(["sh", "-c", "munge -n | unmunge"]).returncode != 0:
        if not os.path.exists("/etc/munge/munge.key"):
            skip("no /etc/munge/munge.key (the munge package creates it)")
        os.makedirs("/run/munge", exist_ok=True)
        shutil.chown("/run/munge", "munge", "munge")
        r = sh(["runuser", "-u", "munge", "--", "munged"])
        if r.returncode != 0:
            skip(f"munged does not start: {r.stderr.strip()}")
        if os.path.exists("/run/munge/munged.pid"):
            started.append("/run/munge/munged.pid")
        time.sleep(1)
    for daemon in ("slurmctld", "slurmd"):
        r = sh([daemon, "-f", conf])
        if r.returncode != 0:
            skip(f"{daemon} does not start: {r.stderr.strip()}")
        started.append(os.path.join(work, f"{daemon}.pid"))
    for _ in range(60):
        if sh(["sinfo", "-h", "-o", "%T"]).stdout.strip() == "idle":
            break
        time.sleep(1)
    else:
        skip("the Slurm node does not become idle: " + sh(["sinfo"]).stdout.strip().replace("\n", " | "))

    out = os.path.join(work, "out")
    job_env = dict(env, GHOSTFLIP=args.ghostflip, GHOSTFLIP_SCENE=os.path.join(args.scenes, "dam_break.toml"),
                   GHOSTFLIP_OUT=out,
                   GHOSTFLIP_ARGS="effects=[] domain.cells=[24,24,24] time.end=0.1 output.checkpoint_every=1")

    def submit(name, extra_env=None, sbatch_args=()):
        e = dict(job_env, **(extra_env or {}))
        r = subprocess.run(["sbatch", "--parsable", "-n", "2", "--chdir", ROOT, "--output",
                            os.path.join(work, f"{name}.out"), *sbatch_args, SBATCH],
                           capture_output=True, text=True, env=e)
        c.check(r.returncode == 0, f"{name}: sbatch accepts the script ({r.stderr.strip()})")
        return r.stdout.strip().split(";")[0]

    def wait(job, timeout=300):
        t0 = time.time()
        while time.time() - t0 < timeout:
            if sh(["squeue", "-h", "-j", job]).stdout.strip() == "":
                return True
            time.sleep(1)
        return False

    def log(name):
        p = os.path.join(work, f"{name}.out")
        return open(p).read() if os.path.exists(p) else ""

    # 1. A fresh run on the 2 tasks Slurm gives.
    job = submit("first")
    c.check(wait(job), "first: the job ends within 300 s")
    text = log("first")
    c.check("2 ranks as" in text, "first: ghostflip runs on the job's 2 tasks")
    c.check("ghostflip exited with 0" in text, "first: ghostflip exits 0")
    rows = gftest.read_stats(out) if os.path.exists(os.path.join(out, "stats.csv")) else []
    c.check(len(rows) == 4, f"first: frames 0..3 in stats.csv (got {len(rows)})")
    c.check(len(glob.glob(os.path.join(out, "frame_*.h5"))) == 4, "first: 4 frame files")
    c.check(len(glob.glob(os.path.join(out, "checkpoint_*.h5"))) > 0, "first: checkpoints")

    # 2. Submitted again: goes on from the newest checkpoint to the new end.
    job = submit("again", {"GHOSTFLIP_RESTART_ARGS": "time.end=0.2"})
    c.check(wait(job), "again: the job ends within 300 s")
    text = log("again")
    c.check("going on from the newest checkpoint" in text and "restart: from" in text,
            "again: the job restarts from the checkpoint")
    c.check("ghostflip exited with 0" in text, "again: ghostflip exits 0")
    rows = gftest.read_stats(out)
    c.check([int(r["frame"]) for r in rows] == list(range(7)), f"again: frames 0..6 in stats.csv (got {len(rows)})")

    # 3. SIGTERM to the batch shell (the time limit's --signal=B:TERM): a
    # checkpoint and exit 4. A longer run, signalled after its first frame.
    out3 = os.path.join(work, "out3")
    job = submit("signal", {"GHOSTFLIP_OUT": out3,
                            "GHOSTFLIP_ARGS": "effects=[] domain.cells=[24,24,24] time.end=20"})
    t0 = time.time()
    while "frame    1/" not in log("signal") and time.time() - t0 < 120:
        time.sleep(0.5)
    # --signal=B:TERM signals the batch shell alone (scancel --batch also
    # signals its children, which then get it twice): so the shell's pid.
    shell = None
    for pid in os.listdir("/proc"):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if f"job{int(job):05d}/slurm_script".encode() in f.read():
                    shell = int(pid)
        except (OSError, ValueError):
            pass
    c.check(shell is not None, "signal: the job's batch shell found")
    if shell:
        os.kill(shell, signal.SIGTERM)
    c.check(wait(job), "signal: the job ends within 300 s")
    text = log("signal")
    c.check("asking ghostflip for a checkpoint" in text, "signal: the batch shell passes SIGTERM on")
    c.check("ghostflip exited with 4" in text, "signal: ghostflip exits 4 (stopped with a checkpoint)")
    c.check(len(glob.glob(os.path.join(out3, "checkpoint_*.h5"))) == 1, "signal: one checkpoint written")
    if c.failed:
        for name in ("first", "again", "signal"):
            print(f"--- {name}.out ---\n{log(name)[-3000:]}")
finally:
    stop()
    shutil.rmtree(work, ignore_errors=True)
c.finish()
