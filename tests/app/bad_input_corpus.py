#!/usr/bin/python3
"""The bad-input corpus (issue #22): for every ngarig command that reads a file, each class of bad input
that applies to its format (empty, truncated, garbage, huge counts, NaN/inf, overflowing integers, deep
nesting, YAML aliases, duplicate keys, a folder or a symbolic link where a file belongs, ...) is made
here from a good file, and the command must answer with exit 2 and a message naming the file -- and the
field, where one field is at fault -- within a time bound (30 s) and a memory bound (RLIMIT_AS 4 GiB).
Nothing but the exit status and the message is judged; a crash (a signal, exit 134/139), exit 1, a
silent acceptance or a run past the bound fails the case.

Usage: bad_input_corpus.py NGARIG WORKDIR [--table FILE] [--write-fuzz-seeds DIR]
  --table: the markdown table for docs/testing.md
  --write-fuzz-seeds: also write the corpus's session.json, mesh and can.log inputs of at most 8 KiB as
  seeds for the libFuzzer targets (DIR/session_loader, DIR/mesh_loader, DIR/candump_log: tests/fuzz/corpus)
"""
import concurrent.futures
import json
import os
import resource
import shutil
import struct
import subprocess
import sys
import time
import zlib

ngarig, work = sys.argv[1], sys.argv[2]
table_out = sys.argv[sys.argv.index("--table") + 1] if "--table" in sys.argv else None
seeds_out = sys.argv[sys.argv.index("--write-fuzz-seeds") + 1] if "--write-fuzz-seeds" in sys.argv else None
fuzz_seeds = []  # (target, name, content)


def seed(target, name, content):
    data = content.encode() if isinstance(content, str) else content
    if len(data) <= 8192:
        fuzz_seeds.append((target, "bad_" + "".join(ch if ch.isalnum() else "_" for ch in name), data))
TIME_S = 30
MEM_BYTES = 4 << 30

shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)


def run(argv, cwd=None, timeout=120):
    return subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace",
                          cwd=cwd, timeout=timeout)


# ---- good inputs to start from ----
base = os.path.join(work, "base")
p = run([ngarig, "--log-level", "warn", "sim", "render", "--views", "3", "--out", base, "--truth-cameras"])
if p.returncode != 0:
    print(p.stdout)
    sys.exit("FAIL: sim render for the base session")
with open(os.path.join(base, "session.json")) as f:
    good_session = f.read()
rig_yaml = run([ngarig, "config", "init"]).stdout
layout_json = os.path.join(work, "layout.json")
p = run([ngarig, "board", "--out", os.path.join(work, "board.svg"), "--write-layout", layout_json])
if p.returncode != 0:
    print(p.stdout)
    sys.exit("FAIL: board --write-layout")
with open(layout_json) as f:
    good_layout = f.read()
good_ply = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
            "0 0 0\n0.05 0 0\n0 0.05 0\n0 0 0.05\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")
good_obj = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
good_off = "OFF\n4 4 0\n0 0 0\n0.05 0 0\n0 0.05 0\n0 0 0.05\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"
good_canlog = "(1700000000.000000) can0 701#05\n(1700000000.100000) can0 181#3706\n"
good_faults = '{"fault_at_ms": 5000}'
good_par = ("2\nview_000.png 565 0 320 0 565 240 0 0 1 1 0 0 0 1 0 0 0 1 0 0 0.5\n"
            "view_001.png 565 0 320 0 565 240 0 0 1 1 0 0 0 1 0 0 0 1 0 0 0.5\n")
# axes.json from a plan of the tetrahedron
tet = os.path.join(work, "tet.ply")
with open(tet, "w") as f:
    f.write(good_ply)
axes_json = os.path.join(work, "axes.json")
p = run([ngarig, "--log-level", "warn", "plan", "--mesh", tet, "--profile", "cad", "--out", axes_json])
good_axes = open(axes_json).read() if p.returncode == 0 else None
if good_axes is None:
    print(p.stdout[-2000:])
    print("note: plan of the tetrahedron failed; axes.json cases use a hand-written panel")
    good_axes = json.dumps({"format": "ngarig-axes", "version": 1, "axes": []})

DEEP_JSON = "[" * 100000 + "]" * 100000
DEEP_YAML = "a:\n" + "".join("  " * i + "- \n" for i in range(1, 200))
ALIAS_BOMB = ("a: &a [x,x,x,x,x,x,x,x,x]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\n"
              "d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\ne: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\n"
              "f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]\ng: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]\n"
              "h: [*g,*g,*g,*g,*g,*g,*g,*g,*g]\n")
GARBAGE = bytes((i * 197 + 89) % 256 for i in range(4096))


def json_set(text, path, raw):
    """`text` (JSON) with the value at `path` (a list of keys/indices) replaced by the raw JSON text `raw`."""
    marker = "\u0000MARK\u0000"
    d = json.loads(text)
    o = d
    for k in path[:-1]:
        o = o[k]
    o[path[-1]] = marker
    return json.dumps(d, indent=1).replace(json.dumps(marker), raw)


def yaml_replace(text, key, value):
    out = []
    for line in text.splitlines():
        s = line.lstrip()
        if s.startswith(key + ":"):
            indent = line[:len(line) - len(s)]
            line = f"{indent}{key}: {value}"
        out.append(line)
    return "\n".join(out) + "\n"


# ---- the cases ----
# Each: (input, class, setup(dir) -> (argv, the file that must be named, a field that must be named or None)).
cases = []


def case(inp, cls, setup):
    cases.append((inp, cls, setup))


def write(path, content):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb" if isinstance(content, bytes) else "w") as f:
        f.write(content)
    return path


def session_case(cls, content=None, field=None, mutate=None, command="calibrate"):
    """A copy of the base session with session.json replaced (or mutated by `mutate(dir)`)."""

    def setup(d):
        s = os.path.join(d, "s")
        shutil.copytree(base, s)
        if content is not None:
            write(os.path.join(s, "session.json"), content)
        if mutate is not None:
            mutate(s)
        argv = {"calibrate": [ngarig, "calibrate", s],
                "reconstruct": [ngarig, "reconstruct", s, "--out", os.path.join(d, "r")],
                "plan": [ngarig, "plan", s, "--out", os.path.join(d, "a.json")],
                "scan --resume": [ngarig, "scan", "--sim", "--camera", "test", "--resume", s]}[command]
        return argv, os.path.join(s, "session.json") if mutate is None else s, field

    case(f"session.json ({command})", cls, setup)
    if content is not None:
        seed("session_loader", cls, content)


session_case("empty", "")
session_case("truncated", good_session[: len(good_session) // 2])
session_case("garbage", GARBAGE)
session_case("NaN", json_set(good_session, ["views", 0, "commanded_deg"], "NaN"), "commanded_deg")
session_case("1e999", json_set(good_session, ["views", 0, "commanded_deg"], "1e999"))
session_case("huge integer", json_set(good_session, ["views", 0, "index"], "18446744073709551617"), "index")
session_case("wrong type", json_set(good_session, ["views", 0, "width_px"], '"wide"'), "width_px")
session_case("deep nesting", json_set(good_session, ["x_deep"], DEEP_JSON))
session_case("a folder", mutate=lambda s: (os.remove(os.path.join(s, "session.json")),
                                           os.mkdir(os.path.join(s, "session.json"))))
session_case("symlinked frames/", mutate=lambda s: (shutil.move(os.path.join(s, "frames"), s + "-frames"),
                                                    os.symlink(s + "-frames", os.path.join(s, "frames"))),
             command="scan --resume")
session_case("frame garbage", mutate=lambda s: write(os.path.join(s, "frames", "view_001.png"), GARBAGE),
             field="view_001")
IHDR = b"IHDR" + struct.pack(">II", 100000, 100000) + b"\x08\x02\x00\x00\x00"  # 100000 x 100000 RGB, a valid CRC
HUGE_PNG = b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + IHDR + struct.pack(">I", zlib.crc32(IHDR))
session_case("frame huge header", mutate=lambda s: write(os.path.join(s, "frames", "view_001.png"), HUGE_PNG),
             field="view_001")
session_case("19 of 20 views complete", json_set(good_session, ["rig", "steps"], "4"), command="reconstruct")
session_case("NaN camera", json_set(good_session, ["views", 0, "camera", "K", 0], "NaN"), command="reconstruct")
session_case("truncated", good_session[:100], command="plan")
session_case("truncated", good_session[:100], command="scan --resume")


def rig_case(cls, content, field=None, command="config check"):
    def setup(d):
        f = write(os.path.join(d, "rig.yaml"), content)
        if command == "config check":
            return [ngarig, "config", "check", f], f, field
        return [ngarig, "scan", "--sim", "--camera", "test", "--config", f, "--out", os.path.join(d, "s")], f, field

    case("rig.yaml (config check)" if command == "config check" else "scan config (scan --config)", cls, setup)


rig_case("truncated", rig_yaml[: rig_yaml.index("\n", len(rig_yaml) // 3) + 1] + "  node_id: [1,\n")
rig_case("garbage", GARBAGE)
rig_case("NaN", yaml_replace(rig_yaml, "profile_velocity_deg_s", ".nan"), "profile_velocity_deg_s")
rig_case("inf", yaml_replace(rig_yaml, "profile_velocity_deg_s", ".inf"), "profile_velocity_deg_s")
rig_case("overflowing integer", yaml_replace(rig_yaml, "node_id", "4294967298"), "node_id")
rig_case("wrong type", yaml_replace(rig_yaml, "steps", "many"), "steps")
rig_case("unknown key", rig_yaml + "scan_speed: 3\n", "scan_speed")
rig_case("duplicate key", rig_yaml + "drive:\n  node_id: 2\n", "drive")
rig_case("alias bomb", ALIAS_BOMB)
rig_case("deep nesting", DEEP_YAML)
rig_case("non-scalar key", "? [a, b]\n: 1\n")
rig_case("overflowing integer", "drive:\n  node_id: 4294967298\n", "node_id", command="scan --config")
rig_case("NaN", "drive:\n  profile_velocity_deg_s: .nan\n", "profile_velocity_deg_s", command="scan --config")
rig_case("alias bomb", ALIAS_BOMB, command="scan --config")


def rig_dir_case(command):
    def setup(d):
        os.mkdir(os.path.join(d, "rig.yaml"))
        f = os.path.join(d, "rig.yaml")
        if command == "config check":
            return [ngarig, "config", "check", f], f, None
        return [ngarig, "scan", "--sim", "--camera", "test", "--config", f, "--out", os.path.join(d, "s")], f, None

    case("rig.yaml (config check)" if command == "config check" else "scan config (scan --config)", "a folder", setup)


rig_dir_case("config check")
rig_dir_case("scan --config")


def layout_case(cls, content, field=None, ext="json", command="board"):
    def setup(d):
        f = write(os.path.join(d, "layout." + ext), content)
        if command == "board":
            return [ngarig, "board", "--layout", f, "--out", os.path.join(d, "b.svg")], f, field
        s = os.path.join(d, "s")
        shutil.copytree(base, s)
        return [ngarig, "calibrate", s, "--layout", f], f, field

    case(f"board layout ({command})", cls, setup)


layout = json.loads(good_layout)
first_board = ["boards", 0] if isinstance(layout, dict) and "boards" in layout else None
layout_case("empty", "")
layout_case("truncated", good_layout[: len(good_layout) // 2])
layout_case("garbage", GARBAGE)
if first_board:
    b0 = layout["boards"][0]
    if "rows" in b0:
        layout_case("overflowing integer", json_set(good_layout, first_board + ["rows"], "4294967298"), "rows")
        layout_case("huge count", json_set(good_layout, first_board + ["rows"], "1000000000"), "rows")
    for k in ("tag_size_mm", "tag_mm", "tag_size_m", "size_mm"):
        if k in b0:
            layout_case("NaN", json_set(good_layout, first_board + [k], "NaN"), k)
            layout_case("1e999", json_set(good_layout, first_board + [k], "1e999"), "1e999")  # no field: JSON syntax
            break
    if "first_id" in b0:
        layout_case("overflowing integer", json_set(good_layout, first_board + ["first_id"], "2147483647"), "first_id")
layout_case("deep nesting", json_set(good_layout, ["x"], DEEP_JSON) if isinstance(layout, dict) else DEEP_JSON)
layout_case("alias bomb", ALIAS_BOMB, ext="yaml")
layout_case("duplicate key", "boards: []\nboards: []\n", "boards", ext="yaml")
layout_case("garbage", GARBAGE, command="calibrate --layout")


def mesh_case(cls, content, ext, field=None, command="plan"):
    def setup(d):
        f = write(os.path.join(d, "m." + ext), content)
        if command == "plan":
            return [ngarig, "plan", "--mesh", f, "--out", os.path.join(d, "a.json")], f, field
        return [ngarig, "sim", "render", "--object", f, "--views", "1", "--out", os.path.join(d, "s")], f, field

    case(f"mesh .{ext} ({command})", cls, setup)
    seed("mesh_loader", f"{cls}.{ext}", content)


mesh_case("empty", "", "ply")
mesh_case("truncated", good_ply[: len(good_ply) - 20], "ply")
mesh_case("garbage", GARBAGE, "ply")
mesh_case("huge count", good_ply.replace("element vertex 4", "element vertex 1000000000"), "ply", "vertices")
mesh_case("huge count 2^63", good_ply.replace("element vertex 4", "element vertex 9223372036854775808"), "ply")
mesh_case("NaN", good_ply.replace("0.05 0 0\n", "nan 0 0\n", 1), "ply")
mesh_case("index out of range", good_ply.replace("3 0 2 1\n", "3 0 2 99\n"), "ply")
mesh_case("huge polygon", good_ply.replace("element face 4", "element face 1").split("end_header\n")[0]
          + "end_header\n0 0 0\n0.05 0 0\n0 0.05 0\n0 0 0.05\n200000 " + " ".join(["1"] * 200000) + "\n", "ply")
mesh_case("empty", "", "obj")
mesh_case("garbage", GARBAGE, "obj")
mesh_case("index out of range", good_obj.replace("f 1 3 2", "f 1 3 99"), "obj")
mesh_case("NaN", good_obj.replace("v 0.05 0 0", "v nan 0 0"), "obj")
mesh_case("huge count", good_off.replace("4 4 0", "1000000000 4 0"), "off")
mesh_case("truncated", good_off[:30], "off")
mesh_case("huge count", b"\x00" * 80 + struct.pack("<I", 4000000000) + b"\x00" * 50, "stl")
mesh_case("garbage", GARBAGE, "stl")
mesh_case("huge count", good_ply.replace("element vertex 4", "element vertex 1000000000"), "ply", "vertices",
          command="sim render --object")


def mesh_dir_case():
    def setup(d):
        f = os.path.join(d, "m.ply")
        os.mkdir(f)
        return [ngarig, "plan", "--mesh", f, "--out", os.path.join(d, "a.json")], f, None

    case("mesh .ply (plan)", "a folder", setup)


mesh_dir_case()


def axes_case(cls, content, field=None):
    def setup(d):
        f = write(os.path.join(d, "axes.json"), content)
        return [ngarig, "export", f, "--jsonl", os.path.join(d, "out.jsonl")], f, field

    case("axes.json (export)", cls, setup)


axes_case("empty", "")
axes_case("truncated", good_axes[: len(good_axes) // 2])
axes_case("garbage", GARBAGE)
axes_case("deep nesting", DEEP_JSON)
axes_case("1e999", good_axes.replace('"version": 1', '"version": 1e999', 1) if '"version": 1' in good_axes
          else '{"version": 1e999}')
try:
    ax = json.loads(good_axes)
    if ax.get("axes"):
        axes_case("duplicate ranks", json_set(good_axes, ["axes", 1 if len(ax["axes"]) > 1 else 0, "rank"], "1")
                  if len(ax["axes"]) > 1 else good_axes.replace('"rank": 1', '"rank": 0'), "rank")
        first = ax["axes"][0]
        for k in ("width_mm", "opening_mm", "score"):
            if k in first:
                axes_case("NaN", json_set(good_axes, ["axes", 0, k], "NaN"), k)
                break
except (ValueError, KeyError, TypeError):
    pass


def faults_case(cls, content, field=None, command="scan --sim-faults"):
    def setup(d):
        f = write(os.path.join(d, "faults.json"), content)
        if command == "scan --sim-faults":
            return [ngarig, "scan", "--sim", "--camera", "test", "--sim-faults", f, "--out", os.path.join(d, "s")], f, field
        return [ngarig, "drive", "--sim", "--sim-faults", f, "status"], f, field

    case(f"sim faults ({command})", cls, setup)


faults_case("empty", "")
faults_case("garbage", GARBAGE)
faults_case("1e999", '{"fault_at_ms": 1e999}')
faults_case("unknown key", '{"fault_at_mss": 5}', "fault_at_mss")
faults_case("out of range", '{"bus_to_master": {"drop_rate": 7}}', "drop_rate")
faults_case("deep nesting", DEEP_JSON)
faults_case("wrong type", '{"bus_off": {"at_ms": "soon"}}', "at_ms", command="drive --sim-faults")


def faults_dir_case():
    def setup(d):
        f = os.path.join(d, "faults.json")
        os.mkdir(f)
        return [ngarig, "scan", "--sim", "--camera", "test", "--sim-faults", f, "--out", os.path.join(d, "s")], f, None

    case("sim faults (scan --sim-faults)", "a folder", setup)


faults_dir_case()


def canlog_case(cls, content, field=None):
    def setup(d):
        f = write(os.path.join(d, "can.log"), content)
        return [ngarig, "canlog", "decode", f], f, field

    case("can.log (canlog decode)", cls, setup)
    seed("candump_log", cls, content)


canlog_case("truncated line", good_canlog + "(1700000000.2")
canlog_case("garbage", GARBAGE)
canlog_case("huge line", good_canlog + "(1700000000.300000) can0 181#" + "AB" * 100000 + "\n")
canlog_case("bad frame", good_canlog + "(1700000000.300000) can0 GGG#00\n")


def canlog_dir_case():
    def setup(d):
        f = os.path.join(d, "can.log")
        os.mkdir(f)
        return [ngarig, "canlog", "decode", f], f, None

    case("can.log (canlog decode)", "a folder", setup)


canlog_dir_case()


def rigfile_case(cls, content, field=None, ext="yaml"):
    def setup(d):
        f = write(os.path.join(d, "rig." + ext), content)
        return [ngarig, "sim", "render", "--rig", f, "--views", "1", "--out", os.path.join(d, "s")], f, field

    case("sim rig (sim render --rig)", cls, setup)


rigfile_case("garbage", GARBAGE)
rigfile_case("alias bomb", ALIAS_BOMB)
rigfile_case("deep nesting", DEEP_JSON, ext="json")
rigfile_case("1e999", '{"camera": {"fx_px": 1e999}}', ext="json")
rigfile_case("unknown key", "cameraa: {}\n", "cameraa")


def par_case(cls, content, field=None, bare=False):
    def setup(d):
        f = write(os.path.join(d, "x_par.txt"), content)
        for i in range(2 if not bare else 1):
            shutil.copy(os.path.join(base, "frames", "view_000.png"), os.path.join(d, f"view_00{i}.png"))
        if bare:  # run in the par file's folder, its second image missing: the image is named
            return [ngarig, "reconstruct", "--middlebury", "x_par.txt", "--out", os.path.join(d, "r")], "view_001.png", field
        return [ngarig, "reconstruct", "--middlebury", f, "--out", os.path.join(d, "r")], f, field

    case("Middlebury par (reconstruct --middlebury)", cls, setup)


par_case("empty", "")
par_case("truncated", good_par[:40])
par_case("garbage", GARBAGE)
par_case("huge count", "1000000000\n" + good_par.split("\n", 1)[1])
par_case("NaN", good_par.replace("565 0 320", "nan 0 320", 1))
par_case("a bare file name, an image missing", good_par, bare=True)


def robot_case(cls, content, field=None):
    def setup(d):
        f = write(os.path.join(d, "robot.json"), content)
        return [ngarig, "plan", "--mesh", tet, "--profile", "cad", "--robot-from-table", f, "--out",
                os.path.join(d, "a.json")], f, field

    case("robot_from_table (plan --robot-from-table)", cls, setup)


robot_case("garbage", GARBAGE)
robot_case("NaN", '{"R": [1,0,0,0,1,0,0,0,NaN], "t": [0,0,0]}')
robot_case("short", '{"R": [1,0,0], "t": [0,0,0]}', "R")


if seeds_out:
    for target, name, data in fuzz_seeds:
        os.makedirs(os.path.join(seeds_out, target), exist_ok=True)
        with open(os.path.join(seeds_out, target, name), "wb") as f:
            f.write(data)
    print(f"wrote {len(fuzz_seeds)} fuzz seeds under {seeds_out}")

# ---- run them ----
def limits():
    resource.setrlimit(resource.RLIMIT_AS, (MEM_BYTES, MEM_BYTES))


def judge(i, c):
    inp, cls, setup = c
    d = os.path.join(work, f"case{i:03d}")
    os.makedirs(d)
    argv, named, field = setup(d)
    t0 = time.monotonic()
    try:
        p = subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace",
                           cwd=d, timeout=TIME_S, preexec_fn=limits)
        rc, out = p.returncode, p.stdout
    except subprocess.TimeoutExpired as e:
        rc, out = "timeout", (e.output or b"").decode(errors="replace") if isinstance(e.output, bytes) else (e.output or "")
    dt = time.monotonic() - t0
    problems = []
    if rc != 2:
        problems.append(f"exit {rc}" + (" (killed by signal %d)" % -rc if isinstance(rc, int) and rc < 0 else ""))
    name_ok = named in out or os.path.basename(named) in out
    if rc == 2 and not name_ok:
        problems.append(f"the message does not name {os.path.basename(named)}")
    if rc == 2 and field and field not in out:
        problems.append(f"the message does not name the field '{field}'")
    msg = ""
    for line in out.replace(d + "/", "").replace(work + "/", "").splitlines():
        if "[error]" in line or line.startswith("error") or "Error:" in line:
            msg = line.strip()
            break
    if not msg and out.strip():
        msg = out.replace(d + "/", "").strip().splitlines()[-1]
    return dict(input=inp, cls=cls, argv=" ".join(os.path.basename(a) if a.startswith(work) else a for a in argv[1:]),
                exit=rc, seconds=dt, problems=problems, message=msg[:300])


with concurrent.futures.ThreadPoolExecutor(max_workers=4) as ex:
    results = list(ex.map(lambda ic: judge(*ic), enumerate(cases)))

failures = [r for r in results if r["problems"]]
for r in results:
    print(f"{'FAIL' if r['problems'] else 'ok  '} {r['input']:<44} {r['cls']:<24} exit {r['exit']!s:<7} "
          f"{r['seconds']:6.2f} s  {'; '.join(r['problems'])}\n       {r['message']}")
if table_out:
    with open(table_out, "w") as f:
        f.write("| input (command) | class | exit | s | named | message (first error line) |\n|---|---|---|---|---|---|\n")
        for r in results:
            m = r["message"].replace("|", "\\|")
            m = m[m.find("]", m.find("]") + 1) + 1:].strip() if m.startswith("[") else m
            f.write(f"| {r['input']} | {r['cls']} | {r['exit']} | {r['seconds']:.2f} | "
                    f"{'no: ' + '; '.join(r['problems']) if r['problems'] else 'yes'} | {m[:160]} |\n")
print(f"\n{len(results)} cases, {len(failures)} failing; slowest {max(r['seconds'] for r in results):.2f} s "
      f"(bound {TIME_S} s, {MEM_BYTES >> 30} GiB)")
if failures:
    sys.exit(1)
print("PASS")
shutil.rmtree(work, ignore_errors=True)
