#!/usr/bin/python3
"""`ngarig run` on a full disk (issue #17): a small tmpfs, mounted in a private mount namespace
(`unshare -m`, or `unshare -rm` where the test is not root), so nothing outside the test sees it.

A. `ngarig run --sim` on 1 MiB: the scan cannot write a frame. Exit 5 (storage), the message names a
   file on the full disk, the motor stopped (the message, and the sim drive's own state at exit: the
   ground truth `scan --sim` logs, not read from the bus), the session loads and every frame it lists
   decodes (python3-opencv), no temporary file is left. Then the disk grows and `ngarig scan --resume`
   completes the session, every frame that was there before unchanged.
B. `ngarig run --from` the recorded session on a disk that holds the copy and little more: a later
   stage cannot write its results. Exit 5 naming the file; the session still loads; every JSON file
   is whole; no temporary file is left.

usage: full_disk.py NGARIG RECORDED_SESSION WORK
Exit 0: every check held; 1: a check failed; 77: no private tmpfs can be mounted here (skipped, said why).
"""
import glob
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys

SKIP = 77


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def run(cmd, **kw):
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)
    return p.returncode, p.stdout + p.stderr


def temporaries(root):
    return [p for p in glob.glob(os.path.join(root, "**", ".*"), recursive=True) if ".tmp-" in os.path.basename(p)]


def check_session(dir_):
    import cv2  # python3-opencv

    with open(os.path.join(dir_, "session.json")) as f:
        s = json.load(f)
    listed = 0
    for key in ("views", "background"):
        for v in s.get(key, []):
            if v.get("status") != "ok":
                continue
            img = cv2.imread(os.path.join(dir_, v["file"]), cv2.IMREAD_UNCHANGED)
            if img is None:
                fail(f"{dir_}: {v['file']} is listed ok but does not decode")
            listed += 1
    return s, listed


def check_json_files(root):
    for p in glob.glob(os.path.join(root, "**", "*.json"), recursive=True):
        try:
            with open(p) as f:
                json.load(f)
        except Exception as e:  # noqa: BLE001
            fail(f"{p} is not whole JSON after the failed write: {e}")


def digests(dir_):
    out = {}
    for p in glob.glob(os.path.join(dir_, "frames", "*")) + glob.glob(os.path.join(dir_, "background", "*")):
        with open(p, "rb") as f:
            out[p] = hashlib.sha256(f.read()).hexdigest()
    return out


def inner(ngarig, recorded, mnt):
    # ---- A: the scan of `run --sim` hits the full disk ----
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", mnt], check=True)
    out = os.path.join(mnt, "run")
    rc, log = run([ngarig, "run", "--sim", "--out", out])
    print(f"A. run --sim on 1 MiB: exit {rc}")
    if rc != 5:
        fail(f"A: exit {rc}, want 5 (storage)\n{log[-3000:]}")
    m = re.search(r"writing (\S+) failed: ([^\n]*)", log)
    if not m or not m.group(1).startswith(mnt):
        fail(f"A: no message naming the file on the full disk\n{log[-3000:]}")
    print(f"   named: {m.group(1)}: {m.group(2)[:60]}")
    if "motor stopped" not in log:
        fail(f"A: the log does not say the motor stopped\n{log[-3000:]}")
    truth = re.search(r"sim drive at exit \(ground truth[^)]*\): state=([^\n]*?) velocity_counts_s=(\S+)", log)
    if not truth:
        fail("A: no 'sim drive at exit' line")
    state, velocity = truth.group(1), float(truth.group(2))
    if state not in ("Switch on disabled", "Ready to switch on", "Switched on", "Fault", "Not ready to switch on") or velocity != 0:
        fail(f"A: the sim drive was left in '{state}' at {velocity} counts/s")
    print(f"   the drive at exit (ground truth): {state}, {velocity} counts/s")
    s, listed = check_session(out)
    if s.get("status") == "complete":
        fail("A: the session says complete on a full disk")
    if temporaries(mnt):
        fail(f"A: temporaries left: {temporaries(mnt)}")
    check_json_files(out)
    before = digests(out)
    print(f"   session {s.get('status')}, {listed} frame(s) listed and decoded, no temporaries")
    # Room again: the scan resumes and completes; what was there stays.
    subprocess.run(["mount", "-o", "remount,size=256m", mnt], check=True)
    rc, log = run([ngarig, "scan", "--sim", "--resume", out])
    if rc != 0:
        fail(f"A: the resume exited {rc}\n{log[-3000:]}")
    s, listed = check_session(out)
    if s.get("status") != "complete":
        fail(f"A: after the resume the session is {s.get('status')}")
    after = digests(out)
    changed = [p for p, h in before.items() if after.get(p) != h]
    if changed:
        fail(f"A: the resume changed frames that were there: {changed}")
    print(f"   resumed: complete, {listed} frames, the {len(before)} earlier files unchanged")
    subprocess.run(["umount", mnt], check=True)

    # ---- B: a later stage of `run --from` hits the full disk ----
    kib = int(subprocess.run(["du", "-s", "--block-size=1024", recorded], capture_output=True, text=True,
                             check=True).stdout.split()[0])
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={kib + 128}k", "tmpfs", mnt], check=True)
    out = os.path.join(mnt, "from")
    rc, log = run([ngarig, "run", "--from", recorded, "--out", out])
    print(f"B. run --from on {kib + 128} KiB (the session is {kib} KiB): exit {rc}")
    if rc != 5:
        fail(f"B: exit {rc}, want 5 (storage)\n{log[-3000:]}")
    m = re.search(r"writing (\S+) failed", log) or re.search(r"(/\S+): No space left", log)
    if not m or not m.group(1).startswith(mnt):
        fail(f"B: no message naming the file on the full disk\n{log[-3000:]}")
    stage = re.search(r"\[\d+/\d+\] (\w+) FAILED \(exit 5\)", log)
    print(f"   named: {m.group(1)} (stage {stage.group(1) if stage else '?'})")
    check_session(out)
    check_json_files(out)
    if temporaries(mnt):
        fail(f"B: temporaries left: {temporaries(mnt)}")
    print("   the session loads, every JSON file is whole, no temporaries")
    subprocess.run(["umount", mnt], check=True)
    print("PASS")


def main():
    if len(sys.argv) == 5 and sys.argv[1] == "--inner":
        inner(sys.argv[2], sys.argv[3], sys.argv[4])
        return
    if len(sys.argv) != 4:
        print(__doc__)
        sys.exit(2)
    ngarig, recorded, work = (os.path.abspath(a) for a in sys.argv[1:])
    shutil.rmtree(work, ignore_errors=True)
    mnt = os.path.join(work, "disk")
    os.makedirs(mnt)
    for prefix in (["unshare", "-m"], ["unshare", "-rm"]):
        probe = subprocess.run(prefix + ["sh", "-c", f"mount -t tmpfs -o size=64k tmpfs '{mnt}' && umount '{mnt}'"],
                               capture_output=True, text=True)
        if probe.returncode == 0:
            p = subprocess.run(prefix + [sys.executable, os.path.abspath(__file__), "--inner", ngarig, recorded, mnt])
            sys.exit(p.returncode)
    print(f"SKIPPED: no private tmpfs can be mounted here (unshare -m / -rm: {probe.stderr.strip()})")
    sys.exit(SKIP)


if __name__ == "__main__":
    main()
