#!/usr/bin/env python3
"""kill -9 of ngarig mid-move, over a vcan, with two processes (issue #20 defect 2).

`ngarig sim drive --can IFACE` is the drive; `ngarig drive --can IFACE sweep` is the master,
which configures the drive's heartbeat consumer (0x1016) for its own heartbeat (0x77F) and the
abort connection option (0x6007 = 3, quick stop). Mid-move the master is killed with SIGKILL: no
stop command can come from it. The drive must quick-stop by itself within 2 of the master's
heartbeat periods after the master's last heartbeat.

Judged from the wire by python-can, an independent CAN stack, with the kernel's receive
timestamps: the last 0x77F frame, the drive's EMCY 0x8130 (heartbeat error), and its first
TPDO1 statusword showing Quick stop active (or the power stage off).

Usage: supervision_kill_test.py <ngarig> [interface]   (exit 0 pass, 1 fail, 77 skip)
"""
import os
import signal
import statistics
import subprocess
import sys
import time

try:
    import can
except ImportError:
    print("SKIP: python3-can is not installed (apt-get install python3-can)")
    sys.exit(77)

ngarig = sys.argv[1]
iface = sys.argv[2] if len(sys.argv) > 2 else os.environ.get("NGARIG_VCAN_IFACE", "vcan0")
if not os.path.exists(f"/sys/class/net/{iface}"):
    print(f"SKIP: no interface {iface} (run tests/vcan/run-vcan-suite)")
    sys.exit(77)

NODE = 1
MASTER_HB = 0x77F
# ngarig's heartbeat period, with the drive's consumer time set to 1.5 of it (--drive-consumer-factor
# 1.5; the default is 3 x 50 ms). 200 ms rather than the default 50 ms: under the VM's software
# emulation a thread may wake tens of ms late, and a late heartbeat must not trip the drive before
# the kill (the in-process test, firmware_iface/Sim/TurntableFrozenMaster.*, checks the default).
MASTER_PERIOD_MS = int(os.environ.get("NGARIG_KILL_TEST_MASTER_HB_MS", "200"))
log = []  # (kernel timestamp, arbitration id, data)


def fail(msg):
    print("FAIL:", msg)
    for t, i, d in log[-40:]:
        print(f"  {t:.6f} {i:03X} {d.hex(' ')}")
    sys.exit(1)


bus = can.Bus(interface="socketcan", channel=iface, receive_own_messages=False)
drive = subprocess.Popen([ngarig, "--log-level", "warn", "sim", "drive", "--can", iface, "--node", str(NODE)])
master = None
try:
    # The drive process may take seconds to start under emulation.
    deadline = time.time() + 60
    while True:
        m = bus.recv(0.5)
        if m is not None and m.arbitration_id == 0x700 + NODE:
            break
        if time.time() > deadline or drive.poll() is not None:
            fail("the sim drive sent no heartbeat within 60 s")
    master = subprocess.Popen(
        [ngarig, "--log-level", "info", "drive", "--can", iface, "--node", str(NODE), "--boot-timeout-ms", "20000",
         "--sdo-timeout-ms", "1000", "--consumer-factor", "5", "--drive-consumer-factor", "1.5", "--master-heartbeat-ms", str(MASTER_PERIOD_MS),
         "sweep", "--steps", "4"],
        stdout=subprocess.DEVNULL)
    # Wait for a move's set-point (RPDO1 with controlword 0x3F) and then for the drive to be on its
    # way (a TPDO1 without "target reached"), once ngarig has sent at least 3 heartbeats (its producer
    # starts with the first move; under emulation the first move can end before the third).
    setpoint = None
    moving = None
    heartbeats = 0
    deadline = time.time() + 120
    while moving is None or heartbeats < 3:
        m = bus.recv(0.5)
        if time.time() > deadline or master.poll() is not None:
            fail(f"no move seen on the wire (ngarig exited {master.poll()})")
        if m is None or m.is_error_frame:
            continue
        log.append((m.timestamp, m.arbitration_id, bytes(m.data)))
        if m.arbitration_id == MASTER_HB:
            heartbeats += 1
        if m.arbitration_id == 0x200 + NODE and len(m.data) >= 2 and (m.data[0] | m.data[1] << 8) == 0x003F:
            setpoint = m.timestamp
        if setpoint and m.arbitration_id == 0x180 + NODE and len(m.data) >= 2:
            sw = m.data[0] | m.data[1] << 8
            if (sw & 0x6F) == 0x27 and not sw & 0x0400:  # Operation enabled, target not reached
                moving = m.timestamp
            elif sw & 0x0400:
                moving = None  # this move ended: wait for the next one
    time.sleep(0.1)
    os.kill(master.pid, signal.SIGKILL)
    killed = time.time()
    master.wait()
    end = time.time() + 1.5
    while time.time() < end:
        m = bus.recv(0.1)
        if m is not None and not m.is_error_frame:
            log.append((m.timestamp, m.arbitration_id, bytes(m.data)))
finally:
    if master is not None and master.poll() is None:
        master.kill()
    drive.send_signal(signal.SIGTERM)
    try:
        drive.wait(10)
    except subprocess.TimeoutExpired:
        drive.kill()
    bus.shutdown()

hb = [t for t, i, _ in log if i == MASTER_HB]
if len(hb) < 3:
    fail("ngarig's heartbeat (0x77F) was not on the wire")
period = statistics.median(b - a for a, b in zip(hb, hb[1:]))
last_hb = hb[-1]
emcy = next((t for t, i, d in log if t > last_hb and i == 0x80 + NODE and d[:2] == b"\x30\x81"), None)
stop = None
for t, i, d in log:
    if t > last_hb and i == 0x180 + NODE and len(d) >= 2:
        sw = d[0] | d[1] << 8
        if (sw & 0x6F) == 0x07 or (sw & 0x4F) in (0x40, 0x08) or (sw & 0x6F) in (0x21, 0x23):
            stop = (t, sw)
            break
print(f"ngarig's heartbeat period on the wire: {period * 1000:.1f} ms; killed {killed - last_hb:+.3f} s after its "
      f"last heartbeat")
if emcy is None:
    fail("no EMCY 0x8130 from the drive after ngarig's last heartbeat")
if stop is None:
    fail("no statusword showing the quick stop after ngarig's last heartbeat")
print(f"EMCY 0x8130 {1000 * (emcy - last_hb):.1f} ms and quick-stop statusword 0x{stop[1]:04X} "
      f"{1000 * (stop[0] - last_hb):.1f} ms after ngarig's last heartbeat (target <= {2000 * period:.0f} ms)")
if stop[0] - last_hb > 2 * period or emcy - last_hb > 2 * period:
    fail("the drive did not quick-stop within 2 heartbeat periods")
print("PASS: the drive quick-stopped by itself within 2 heartbeat periods of losing ngarig")
