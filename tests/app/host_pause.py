#!/usr/bin/python3
"""A pause of the whole host is not a lost drive and not a dead ngarig.

`ngarig scan --sim` runs the simulated drive in ngarig's own process, so SIGSTOP holds up ngarig's heartbeat
thread, its drive master and the simulated drive together (as a starved CI machine does). No side may count
the time it was not running itself as the other's silence: the scan is paused 4 times for 0.45..2 s (more than
both heartbeat consumer times, 150 ms at the drive and 350 ms at ngarig, and than the master's SDO (2 x 300 ms),
set-point acknowledge (0.9 s) and state (1 s) timeouts) and must complete with no heartbeat loss on either side,
the simulated drive saying it was held up. ngarig's side is its protocol time (fw::RunningTimeClock, which leaves
hold-ups out of every timeout), the drive's its consumers' held_up_after. That the supervision still trips where
only the other side goes silent is held by the unit tests (Turntable.TimeTheLoopWasHeldUpIsNotTheDrivesSilence,
RunningTimeClock.*, SimDriveSupervision.TimeTheDriveWasHeldUpIsNotTheMastersSilence) and the drive-dies tests on
vcan. PAUSES=0.5,1,... (seconds) overrides the pauses.

Usage: host_pause.py NGARIG WORKDIR
"""
import os
import re
import shutil
import signal
import subprocess
import sys
import time

ngarig, work = sys.argv[1], sys.argv[2]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
log_path = os.path.join(work, "scan.log")
with open(log_path, "w") as log:
    p = subprocess.Popen([ngarig, "--log-level", "info", "scan", "--sim", "--camera", "test", "--out",
                          os.path.join(work, "session")], stdout=log, stderr=subprocess.STDOUT)
    time.sleep(3.0)  # connected, homed and moving
    pauses = [float(x) for x in os.environ.get("PAUSES", "0.45,0.9,1.4,2.0").split(",")]
    for pause_s in pauses:
        if p.poll() is not None:
            break
        p.send_signal(signal.SIGSTOP)
        time.sleep(pause_s)
        p.send_signal(signal.SIGCONT)
        time.sleep(1.5)
    rc = p.wait(timeout=180)
text = open(log_path, errors="replace").read()
failures = []
if rc != 0:
    errors = [l for l in text.splitlines() if "[error]" in l]
    failures.append(f"exit {rc}: {errors[:1]}")
m = re.search(r"ground truth, not from the bus\): state=(.*?) velocity_counts_s=\S+ heartbeat_losses=(\d+) "
              r"held_up=(\d+)", text)
if not m:
    failures.append("no 'sim drive at exit (ground truth' line with heartbeat_losses and held_up")
else:
    if int(m.group(2)) != 0:
        failures.append(f"the simulated drive lost ngarig's heartbeat {m.group(2)} time(s)")
    if int(m.group(3)) < len(pauses):
        failures.append(f"the simulated drive was held up {m.group(3)} time(s), {len(pauses)} pauses sent")
    print(f"sim drive at exit: state={m.group(1)} heartbeat_losses={m.group(2)} held_up={m.group(3)}")
if "heartbeat lost" in text:
    failures.append("ngarig declared the drive's heartbeat lost")
if failures:
    print("\n".join(text.splitlines()[-30:]))
    print("FAIL:\n  " + "\n  ".join(failures))
    sys.exit(1)
print(f"PASS: {len(pauses)} host pauses of {min(pauses)}..{max(pauses)} s, the scan completed with no heartbeat loss on either side")
shutil.rmtree(work, ignore_errors=True)
