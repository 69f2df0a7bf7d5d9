#!/usr/bin/python3
"""The fault matrix's targets on one seed of every row (issue #22): `ngarig bench faults --json`, then
each case judged here from its JSON and its kept folder:

- no crash (a signal the case did not send, exit 134/139/127) and no hang;
- the session intact after the fault (every listed frame decodes, no temporaries, no unlisted files);
- resume completes it, and no frame that was there before is lost or changed;
- the stop on the wire (the drive's last statusword in can.log with the power stage off) wherever the
  process lived and the drive had been enabled -- except where the bus is down for good, where no frame
  can reach the wire: there ngarig must say it could not confirm the stop, and the drive's own
  supervision must have stopped it;
- the simulated drive's ground truth when ngarig exits (logged by scan --sim, not read from the bus):
  power stage off and the shaft still, wherever the process lived;
- 'motor stopped' never said where the wire does not show it;
- with no fault, the scan completes (exit 0) and needs no resume;
- where the CAN log could not be written (the write-limit row) the scan stops with exit 5 (storage).

Usage: bench_faults_check.py NGARIG WORKDIR [ROWS]
"""
import json
import os
import shutil
import subprocess
import sys

ngarig, work = sys.argv[1], sys.argv[2]
rows = sys.argv[3] if len(sys.argv) > 3 else "all"
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
out = os.path.join(work, "cases")
js = os.path.join(work, "faults.json")
cmd = [ngarig, "bench", "faults", "--seeds", "1", "--rows", rows, "--jobs", "12", "--timeout-s", "200",
       "--out", out, "--json", js]
print(" ".join(cmd), flush=True)
p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=900)
print(p.stdout[-6000:])
if p.returncode != 0:
    print(f"FAIL: bench faults exited {p.returncode}")
    sys.exit(1)
with open(js) as f:
    cases = json.load(f)["cases"]

failures = []


def fail(case, what):
    failures.append(f"{case['row']} seed {case['seed']} ({case['fault']}): {what}")


def scan_log(case, name="scan.log"):
    with open(os.path.join(out, f"{case['row']}-{case['seed']}", name), errors="replace") as f:
        return f.read()


def show_log_tail(case, name, lines=25):
    """A failed case's log in the test's output: CI keeps no case folder."""
    try:
        tail = scan_log(case, name).splitlines()[-lines:]
    except OSError as e:
        tail = [f"(no {name}: {e})"]
    print(f"--- {case['row']} seed {case['seed']}: last lines of {name}\n  " + "\n  ".join(tail))


for c in cases:
    if c["crashed"]:
        fail(c, f"crashed: exit {c['exit']}")
    if c["hung"]:
        fail(c, "hung")
    if not c["session_intact"]:
        fail(c, f"session not intact: {c.get('session_problem')}")
    if c["resume_needed"] and not c["resume_ok"]:
        fail(c, f"resume failed: {c.get('resume_problem')}")
        show_log_tail(c, "resume.log")
    if c["lost_frames"] != 0:
        fail(c, f"{c['lost_frames']} frame(s) lost")
    if not c["claim_honest"]:
        fail(c, "said the motor stopped where the wire does not show it")
    if c["stop_checked"] and not c["stop_confirmed"]:
        if c["row"] == "bus-off-permanent":
            if "could not confirm the stop" not in scan_log(c):
                fail(c, "bus-off for good: no 'could not confirm the stop' in the scan's log")
            if not c["truth_stopped"]:
                fail(c, "bus-off for good: the drive's own supervision did not stop it (sim truth)")
        else:
            fail(c, f"no stop on the wire: last statusword {c.get('last_statusword')}")
    if not c["killed"] and not c["hung"] and not c["truth_checked"]:
        fail(c, "no 'sim drive at exit (ground truth' line in the scan's log")
    if c["truth_checked"] and not c["truth_stopped"]:
        fail(c, "the sim drive was still enabled or turning when ngarig exited (ground truth)")
    if c["row"] == "none" and (c["exit"] != "0" or c["resume_needed"]):
        fail(c, f"no fault, yet exit {c['exit']}")
    if c["row"] == "write-limit" and c["wire_unrecorded"] and c["exit"] != "5":
        fail(c, f"the CAN log could not be written, yet exit {c['exit']} (want 5, storage)")

print(f"{len(cases)} cases judged")
if failures:
    print("FAIL:\n  " + "\n  ".join(failures))
    sys.exit(1)
print("PASS")
shutil.rmtree(work, ignore_errors=True)
