"""Every bad scene or override stops before the run with exit status 2, a
message naming the file and the key, no crash and nothing in the output folder."""
import os

import gftest

args = gftest.parse_args()
work = os.path.join(args.work, "bad_scenes")
os.makedirs(work, exist_ok=True)
base = os.path.join(args.scenes, "dam_break.toml")
c = gftest.Checks()

def case(name, scene, overrides, expect_in, petsc=(), ranks=1):
    out = gftest.fresh_dir(os.path.join(work, name))
    r = gftest.run(args, ranks, scene, list(overrides) + [f"output.folder={out}"], petsc, check=False)
    msg = r.stderr
    c.check(r.returncode == 2, f"{name}: exit status 2 (got {r.returncode})")
    for e in expect_in:
        c.check(e in msg, f"{name}: message names {e!r}: {msg.strip()[:200]!r}")
    c.check("PETSC ERROR" not in msg and "Segmentation" not in msg and "MPI_ABORT" not in msg, f"{name}: no crash")
    c.check(not os.path.exists(out) or not os.listdir(out), f"{name}: no output written")

def scene_file(name, text):
    path = os.path.join(work, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    return path

case("unknown_key", base, ["time.speed=2"], ["dam_break.toml", "unknown key 'time.speed'"])
case("wrong_type", base, ["time.cfl=\"fast\""], ["key 'time.cfl'", "expected a number"])
case("out_of_range", base, ["flip.flip_ratio=1.5"], ["key 'flip.flip_ratio'", "[0, 1]"])
# The fastest particle may move from cfl to 2 cfl cells (the ghost cells hold 2 cfl).
case("substep_cfl_above", base, ["time.cfl=2", "time.substep_cfl=4.5"], ["key 'time.substep_cfl'", "from cfl to 2 cfl"])
case("substep_cfl_below", base, ["time.cfl=2", "time.substep_cfl=1.5"], ["key 'time.substep_cfl'", "from cfl to 2 cfl"])
case("bad_kernel", base, ["flip.kernel=cubic"], ["key 'flip.kernel'", "\"sharp\""])
case("non_cubic_cells", base, ["domain.cells=[40,20,40]"], ["key 'domain.cells'", "cubic"])
case("block_outside", base, ["fluid.block=[{min=[0.0,0.0,0.0],max=[1.5,0.5,1.0]}]"], ["key 'fluid.block[0]'", "inside the domain"])
case("bad_override", base, ["time.end"], ["unexpected argument 'time.end'", "key=value"])
case("override_not_a_table", base, ["time.end.x=1"], ["override 'time.end.x=1'", "not a table"])
case("missing_file", os.path.join(work, "does_not_exist.toml"), [], ["does_not_exist.toml", "cannot open"])
# A folder given as the scene said "key 'name': expected a non-empty string".
case("scene_is_a_folder", args.scenes, [], [args.scenes, "is a folder, expected a scene file"])
case("checkpoint_every_range", base, ["output.checkpoint_every=-1"], ["key 'output.checkpoint_every'"])
case("checkpoint_keep_range", base, ["output.checkpoint_keep=0"], ["key 'output.checkpoint_keep'"])
case("invalid_toml", scene_file("invalid", "name = \"x\"\n[domain\n"), [], ["invalid.toml", "not valid TOML"])
case("missing_domain", scene_file("nodomain", "name = \"x\"\n[[fluid.block]]\nmin=[0,0,0]\nmax=[1,1,1]\n"), [], ["key 'domain'"])
# A fluid block entirely inside a solid box gives no particle and no liquid cell.
case("zero_liquid", base, ["solid.box=[{min=[0.0,0.0,0.0],max=[0.5,0.75,1.0]}]"], ["key 'fluid'", "zero liquid cells"])
case("unknown_effect", base, ['effects=["foam"]'], ["key 'effects'", "\"thin_sheets\""])
case("sheets_without_effect", base, ["effects=[]", "sheets.alpha2=0.3"], ["key 'sheets'", "thin_sheets"])
case("moving_without_effect", base, ['solid.box=[{min=[0.5,0.0,0.4],max=[0.6,0.3,0.6],angular_velocity=[0.0,1.0,0.0]}]'],
     ["key 'solid.box[0]'", "moving_solids"])
case("moving_effect_nothing_moves", base, ['effects=["moving_solids"]'], ["key 'effects'", "no solid that moves"])
case("keyframes_out_of_order", base, ['effects=["moving_solids"]',
     'solid.box=[{min=[0.5,0.0,0.4],max=[0.6,0.3,0.6],keyframes=[{time=1.0},{time=0.5,angle=10.0}]}]'],
     ["key 'solid.box[0].keyframes[1].time'", "later than the keyframe before"])
case("ramp_with_keyframes", base, ['effects=["moving_solids"]',
     'solid.box=[{min=[0.5,0.0,0.4],max=[0.6,0.3,0.6],ramp=0.2,keyframes=[{time=0.0},{time=0.5,angle=10.0}]}]'],
     ["key 'solid.box[0].ramp'", "0 with keyframes"])
case("negative_ramp", base, ['effects=["moving_solids"]',
     'solid.sphere=[{center=[0.5,0.5,0.5],radius=0.1,velocity=[1.0,0.0,0.0],ramp=-1.0}]'],
     ["key 'solid.sphere[0].ramp'"])
case("unknown_profile", base, ["profile=huge"], ["key 'profile'", "[profiles.huge]"])
case("volume_shift_range", base, ["volume.max_shift=0"], ["key 'volume.max_shift'", "(0, 1]"])
case("volume_every_type", base, ["volume.every=1.5"], ["key 'volume.every'", "an integer"])
case("surface_table_without_effect", base, ["effects=[]", "surface.factor=2"], ["key 'surface'", "effects = [\"surface\""])
case("surface_factor_range", base, ['effects=["surface"]', "surface.factor=0"], ["key 'surface.factor'", "[1, 8]"])
case("ghost_without_sheets", base, ['effects=["ghost_mass"]'], ["key 'effects'", "\"ghost_mass\" needs effect \"thin_sheets\""])
case("sheet_alpha_range", base, ['effects=["thin_sheets"]', "sheets.alpha7=0.9"], ["key 'sheets.alpha7'"])
case("bad_option_value", base, [], ["option -pressure_theta_min", "(0, 1]"], ["-pressure_theta_min", "2"])
# The hostile-user cases of the hard-cases issue: each was exit 0, 1 or a
# hang before.
case("name_with_markup", base, ['name="a&b<c"'], ["key 'name'", "portable file name"])
case("name_with_slash", base, ['name="x/y"'], ["key 'name'", "portable file name"])
case("frame_count", base, ["time.end=300000", "time.fps=10000"], ["key 'time.end'", "at most 99999 frames"])
case("fluid_speed", base, ["fluid.block=[{min=[0.0,0.0,0.0],max=[0.25,0.5,1.0],velocity=[1e300,0.0,0.0]}]"],
     ["key 'fluid.block[0].velocity'", "[-1000, 1000]"])
case("pivot_far", base, ['effects=["moving_solids"]',
     "solid.box=[{min=[0.5,0.0,0.4],max=[0.6,0.3,0.6],angular_velocity=[0.0,1.0,0.0],pivot=[1e300,0.0,0.0]}]"],
     ["key 'solid.box[0].pivot'"])
case("pivot_fast", base, ['effects=["moving_solids"]',
     "solid.box=[{min=[0.5,0.0,0.4],max=[0.6,0.3,0.6],angular_velocity=[0.0,100.0,0.0],pivot=[1000.0,0.0,0.0]}]"],
     ["key 'solid.box[0].angular_velocity'", "at most 1000 m/s"])
case("too_many_ranks", base, ["domain.cells=[4,4,4]", "effects=[]"], ["decomposition: 2 ranks", "use fewer ranks"],
     ranks=2)
case("indices_32bit", base, ["domain.cells=[4096,4096,4096]"], ["key 'domain.cells'", "32-bit indices"])
case("memory", base, ["domain.cells=[1024,1024,1024]"], ["key 'domain.cells'", "GiB per rank", "allows"])
case("unknown_pc_type", base, [], ["-pressure_pc_type nosuch", "rejected"], ["-pressure_pc_type", "nosuch"])
case("unknown_ksp_type", base, [], ["-pressure_ksp_type nosuch", "rejected"], ["-pressure_ksp_type", "nosuch"])
case("preonly_without_factor", base, [], ["preonly", "lu or cholesky"],
     ["-pressure_ksp_type", "preonly", "-pressure_pc_type", "none"])
case("negative_rtol", base, [], ["option -pressure_ksp_rtol", "(0, 1)"], ["-pressure_ksp_rtol", "-5"])
case("mfmg_no_sweeps", base, [], ["option -pressure_mfmg_sweeps", "at least 1"], ["-pressure_mfmg_sweeps", "0"])
case("mfmg_negative_gather", base, [], ["option -pressure_mfmg_gather_cells", "at least 0"],
     ["-pressure_mfmg_gather_cells", "-1"])
case("halo_overlap_not_a_bool", base, [], ["option -halo_overlap", "'maybe'", "expected 1, 0"],
     ["-halo_overlap", "maybe"])
with open(base) as f:
    typo = scene_file("profile_typo", f.read() + "\n[profiles.typo.domain]\ncels = [8, 8, 8]\n")
case("typo_in_unselected_profile", typo, [], ["profile 'typo'", "unknown key 'domain.cels'"])

# Runs that go on: a misspelt PETSc option is named at the end (exit 0); a
# folder name with XML markup still gives well-formed XDMF; a rerun removes
# what the earlier run wrote there (its manifest) and nothing else.
import xml.etree.ElementTree as ET
small = ["domain.cells=[16,16,16]", "time.end=0.07"]
out = gftest.fresh_dir(os.path.join(work, "a&b<c"))
os.makedirs(out)
for mine in ("frame_mydata.h5", "other.xmf"):
    open(os.path.join(out, mine), "w").close()
r = gftest.run(args, 2, base, small + [f"output.folder={out}"], ["-nosuch_option", "3"], check=False)
c.check(r.returncode == 0, f"run with a misspelt option: exit 0 (got {r.returncode})")
c.check("never used" in r.stderr and "-nosuch_option 3" in r.stderr, f"the unused option is named: {r.stderr.strip()[-200:]!r}")
c.check(r.stderr.count("never used") == 1, "named once (rank 0)")
for x in ("dam_break.xmf", "dam_break_grid.xmf"):
    try:
        ET.parse(os.path.join(out, x))
        c.check(True, f"{x} is well-formed XML in a folder named 'a&b<c'")
    except ET.ParseError as e:
        c.check(False, f"{x} is well-formed XML: {e}")
c.check(os.path.isfile(os.path.join(out, "surface.pvd")), "first run wrote the surface series")
r = gftest.run(args, 2, base, small + [f"output.folder={out}", "effects=[]"], check=False)
c.check(r.returncode == 0, "rerun without the surface: exit 0")
left = sorted(os.listdir(out))
c.check("surface.pvd" not in left and "surface" not in left and not any(n.startswith("surface_") for n in left),
        f"the earlier run's surface files are removed: {left}")
c.check("frame_mydata.h5" in left and "other.xmf" in left, "files the program did not write are kept")
c.check("removed" in r.stdout and "ghostflip-manifest.txt" in r.stdout, "the rerun says what it removed")
c.finish()
