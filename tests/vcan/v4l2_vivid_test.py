#!/usr/bin/env python3
"""The camera through a real kernel V4L2 driver: vivid, in the vcan VM (issue #21).

Three processes that talk only through the kernel: `ngarig sim drive --can IFACE` (the drive),
`ngarig scan --can IFACE --camera /dev/videoN` (the master and the camera), and this script, which
listens on the bus with python-can (an independent CAN stack) and drives vivid's fault controls with
v4l2-ctl (v4l-utils).

Cases:
- a clean scan: 20 views, exit 0, every frame decodes at the size the device reports, what the device
  offered in place of the requested format/resolution/controls recorded as warnings in session.json,
  frame timestamps strictly increasing;
- each vivid fault, injected once the session holds 5 object views (disconnect,
  inject_vidioc_qbuf_error, inject_fatal_streaming_error, inject_v4l2_buf_flag_error), and
  inject_vidioc_streamon_error before a scan starts: exit 3 with a message naming the device and the
  fault (ENODEV, VIDIOC_QBUF, the streaming error, V4L2_BUF_FLAG_ERROR, VIDIOC_STREAMON), the motor
  seen stopped on the wire after the fault (the drive's statusword leaves "operation enabled" within
  2 s and stays out of it), the session whole (every listed frame decodes at its listed size, no
  temporaries, no unlisted files in frames/), and `scan --resume` completing it (10 views) once the
  fault is gone (for disconnect: the module reloaded; after the streamon error, which fails before
  the first session.json, a second scan into the same folder);
- inject_v4l2_buf_flag_error with `flagged_frames_tolerated: 1`: the flagged buffer is dropped with a
  warning naming the device and the flag; the scan completes (exit 0) with a whole session.

Usage: v4l2_vivid_test.py <ngarig> [interface]   (exit 0 pass, 1 fail, 77 skip)
Environment: NGARIG_V4L2_CASES (comma list, default all), NGARIG_V4L2_KEEP (keep the folders).
"""
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vcan_helpers  # noqa: E402

try:
    import can
except ImportError:
    print("SKIP: python3-can is not installed (apt-get install python3-can)")
    sys.exit(77)
try:
    import cv2
except ImportError:
    print("SKIP: python3-opencv is not installed (apt-get install python3-opencv)")
    sys.exit(77)

ngarig = sys.argv[1]
iface = vcan_helpers.interface_or_skip(sys.argv)
if not shutil.which("v4l2-ctl"):
    print("SKIP: v4l2-ctl is not installed (apt-get install v4l-utils)")
    sys.exit(77)

NODE = 1
failures = []
# Per fault: the exit status expected, and what the output must say about it.
EXPECTED = {
    "disconnect": (3, "ENODEV"),
    "inject_vidioc_qbuf_error": (3, "VIDIOC_QBUF"),
    "inject_fatal_streaming_error": (3, "streaming error"),
    "inject_vidioc_streamon_error": (3, "VIDIOC_STREAMON"),
    "inject_v4l2_buf_flag_error": (3, "V4L2_BUF_FLAG_ERROR"),
    "tolerated_buf_flag_error": (0, "V4L2_BUF_FLAG_ERROR"),  # the same, with flagged_frames_tolerated: 1
}


def vivid_capture_device():
    for name_file in sorted(glob.glob("/sys/class/video4linux/video*/name")):
        with open(name_file) as f:
            name = f.read().strip()
        if "vivid" not in name:
            continue
        dev = "/dev/" + os.path.basename(os.path.dirname(name_file))
        info = subprocess.run(["v4l2-ctl", "-d", dev, "--info"], capture_output=True, text=True).stdout
        # The node's own capabilities ("Device Caps"), not the driver's union.
        caps = info.split("Device Caps", 1)[-1]
        if "Video Capture" in caps and "Video Capture Multiplanar" not in caps:
            return dev
    return None


def ctl(dev, name, value=1):
    r = subprocess.run(["v4l2-ctl", "-d", dev, "-c", f"{name}={value}"], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"v4l2-ctl -c {name}: {r.stderr.strip()}")


def reload_vivid():
    subprocess.run(["modprobe", "-r", "vivid"], check=True)
    subprocess.run(["modprobe", "vivid"], check=True)
    deadline = time.time() + 20
    while time.time() < deadline:
        dev = vivid_capture_device()
        if dev:
            return dev
        time.sleep(0.2)
    raise RuntimeError("vivid's capture node did not come back after modprobe vivid")


class Wire:
    """Every frame on the bus with the kernel's receive timestamp (python-can, socketcan)."""

    def __init__(self):
        self.bus = can.Bus(interface="socketcan", channel=iface, receive_own_messages=False)
        self.frames = []
        self.lock = threading.Lock()
        self.stop = False
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        while not self.stop:
            m = self.bus.recv(0.2)
            if m is not None and not m.is_error_frame:
                with self.lock:
                    self.frames.append((m.timestamp, m.arbitration_id, bytes(m.data)))

    def mark(self):
        return time.time()

    def statuswords_since(self, t):
        # TPDO1 (0x180 + node) carries the statusword in its first two bytes; an SDO upload of 0x6041
        # (0x580 + node, 0x4B 41 60 00) too.
        out = []
        with self.lock:
            for ts, i, d in self.frames:
                if ts < t:
                    continue
                if i == 0x180 + NODE and len(d) >= 2:
                    out.append((ts, d[0] | d[1] << 8))
                elif i == 0x580 + NODE and len(d) >= 6 and d[0] == 0x4B and d[1] == 0x41 and d[2] == 0x60:
                    out.append((ts, d[4] | d[5] << 8))
        return out

    def close(self):
        self.stop = True
        self.thread.join()
        self.bus.shutdown()


def operation_enabled(sw):
    return (sw & 0x6F) == 0x27


# The fault cases scan 10 views 36 degrees apart (the fault comes at the 5th; the resume takes the other
# 5): what they judge is the stop, the session and the resume, not the view count; the clean scan keeps
# the rig's 20 views.
FAULT_STEPS = 10


def write_config(path, dev_width=640, dev_height=480, tolerated=0, steps=20):
    # Generous timeouts: the VM emulates the CPU (TCG); the drive's consumer of ngarig's heartbeat 5
    # periods of 100 ms (an emulated thread may wake tens of ms late). MJPG, exposure and
    # white balance are asked for on purpose: vivid offers none of them, and the scan must record that,
    # not fail.
    with open(path, "w") as f:
        f.write(
            "camera: {width_px: %d, height_px: %d, fourcc: MJPG, exposure: 150, gain: 50, white_balance_k: 4600,"
            " buffer_size: 1, flagged_frames_tolerated: %d}\n"
            "drive: {node_id: %d, boot_timeout_ms: 20000, sdo_timeout_ms: 1000, heartbeat_consumer_factor: 5,"
            " master_heartbeat_period_ms: 100, drive_consumer_factor: 5, profile_velocity_deg_s: 180, profile_acceleration_deg_s2: 720}\n"
            "scan: {extra_settle_ms: 50, steps: %d, step_deg: %g}\n"
            % (dev_width, dev_height, tolerated, NODE, steps, 360.0 / steps))


def run_scan(args, timeout=240):
    t0 = time.time()
    p = subprocess.run([ngarig, "--log-level", "info", "scan", "--can", iface] + args, capture_output=True,
                       text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr, time.time() - t0


def object_views(session):
    try:
        with open(os.path.join(session, "session.json")) as f:
            return len(json.load(f).get("views", []))
    except (OSError, ValueError):
        # Not written yet, or being replaced: the frames folder tells.
        return len(glob.glob(os.path.join(session, "frames", "view_*")))


def check_session_whole(case, session, want_views=None, want_complete=False):
    with open(os.path.join(session, "session.json")) as f:
        s = json.load(f)
    views = s.get("views", [])
    listed = set()
    for v in views:
        path = os.path.join(session, v["file"])
        listed.add(os.path.normpath(path))
        if v.get("meta_file"):
            listed.add(os.path.normpath(os.path.join(session, v["meta_file"])))
        img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if img is None:
            failures.append(f"{case}: {v['file']} does not decode")
            continue
        if (img.shape[1], img.shape[0]) != (v["width_px"], v["height_px"]):
            failures.append(f"{case}: {v['file']} is {img.shape[1]}x{img.shape[0]}, listed as "
                            f"{v['width_px']}x{v['height_px']}")
    for root, _, files in os.walk(session):
        for name in files:
            full = os.path.normpath(os.path.join(root, name))
            if ".tmp-" in name:
                failures.append(f"{case}: a temporary file was left: {full}")
            if os.path.basename(root) == "frames" and full not in listed:
                failures.append(f"{case}: an unlisted frame: {full}")
    if want_views is not None and len(views) != want_views:
        failures.append(f"{case}: {len(views)} views in session.json, expected {want_views}")
    if want_complete and s.get("status") != "complete":
        failures.append(f"{case}: session status '{s.get('status')}', expected complete")
    return s


def expect(case, cond, what):
    if not cond:
        failures.append(f"{case}: {what}")
    return cond


def clean_scan(dev, work, cfg):
    case = "clean scan"
    session = os.path.join(work, "clean")
    rc, out, dt = run_scan(["--camera", dev, "--config", cfg, "--out", session])
    print(f"[{case}] exit {rc} in {dt:.1f} s")
    if not expect(case, rc == 0, f"exit {rc}, expected 0:\n{out[-3000:]}"):
        return
    s = check_session_whole(case, session, want_views=20, want_complete=True)
    cam = s.get("camera", {})
    print(f"[{case}] camera: {json.dumps(cam)}")
    expect(case, cam.get("backend") == "v4l2" and cam.get("device") == dev, f"camera backend/device: {cam}")
    fmt_out = subprocess.run(["v4l2-ctl", "-d", dev, "--list-formats"], capture_output=True, text=True).stdout
    warnings = " | ".join(cam.get("warnings", []))
    # What the device does not offer must be said, naming the setting.
    if "'MJPG'" not in fmt_out:
        expect(case, "fourcc did not stick" in warnings, f"no fourcc warning although vivid offers no MJPG: {warnings}")
    expect(case, "exposure" in warnings, f"no exposure warning (vivid has no exposure control): {warnings}")
    expect(case, "white" in warnings or "wb" in warnings, f"no white balance warning: {warnings}")
    # The fastest frame rate vivid's webcam input offers at 640x480 (25 fps; it starts at 5).
    expect(case, cam.get("fps", 0) >= 24.9, f"frame rate {cam.get('fps')}, expected the fastest offered (25)")
    # vivid has a gain with an automatic mode: ngarig turns the automatic gain off, and the gain sticks.
    expect(case, cam.get("gain") == 50, f"gain not locked at 50: {cam}")
    expect(case, "gain did not stick" not in warnings, f"gain warning: {warnings}")
    # The frames have the size the camera reports; the size asked for is one vivid's webcam input offers.
    expect(case, (cam.get("width_px"), cam.get("height_px")) == (640, 480), f"size {cam}")
    # The driver's buffer timestamps (CLOCK_MONOTONIC): increasing, and each frame exposed after its
    # view's settle time (the stale buffers flushed).
    stamps = [v.get("t_capture_ns") for v in s["views"]]
    settled = [v.get("t_settled_ns") for v in s["views"]]
    if expect(case, None not in stamps and None not in settled, "views without t_capture_ns / t_settled_ns"):
        expect(case, all(b > a for a, b in zip(stamps, stamps[1:])), f"capture times not increasing: {stamps}")
        stale = [v["index"] for v in s["views"] if v["t_capture_ns"] < v["t_settled_ns"]]
        expect(case, not stale, f"frames exposed before their view settled (stale buffers): views {stale}")
        print(f"[{case}] capture after settle: min {min(c - t for c, t in zip(stamps, settled)) / 1e6:.1f} ms, "
              f"max {max(c - t for c, t in zip(stamps, settled)) / 1e6:.1f} ms")


def fault_case(dev, work, cfg, wire, case):
    control = "inject_v4l2_buf_flag_error" if case == "tolerated_buf_flag_error" else case
    if case == "tolerated_buf_flag_error":
        cfg = os.path.join(work, "rig-tolerant.yaml")
        write_config(cfg, tolerated=1, steps=FAULT_STEPS)
    session = os.path.join(work, case)
    before_streamon = control == "inject_vidioc_streamon_error"
    if before_streamon:
        ctl(dev, control)
    t_fault = None
    p = subprocess.Popen([ngarig, "--log-level", "info", "scan", "--can", iface, "--camera", dev, "--config", cfg,
                          "--out", session], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out_chunks = []
    reader = threading.Thread(target=lambda: out_chunks.append(p.stdout.read()), daemon=True)
    reader.start()
    deadline = time.time() + 240
    if not before_streamon:
        while p.poll() is None and time.time() < deadline:
            if object_views(session) >= 5:
                t_fault = time.time()
                ctl(dev, control)
                break
            time.sleep(0.05)
    try:
        rc = p.wait(timeout=max(1, deadline - time.time()))
    except subprocess.TimeoutExpired:
        p.kill()
        rc = "hang"
    reader.join(5)
    out = "".join(out_chunks)
    last = [l for l in out.splitlines() if l.strip()][-3:]
    print(f"[{case}] exit {rc}; {' / '.join(last)}")
    if not before_streamon:
        expect(case, t_fault is not None, "the scan ended before the session held 5 views")
    want_rc, want_text = EXPECTED[case]
    expect(case, rc == want_rc, f"exit {rc}, expected {want_rc}:\n{out[-3000:]}")
    said = [l for l in out.splitlines() if want_text in l]
    expect(case, said and dev in said[0], f"no line names {dev} and '{want_text}':\n{out[-1500:]}")
    if said:
        print(f"[{case}] said: {said[0][:300]}")
    unseen = want_rc == 0
    # The motor: after the fault, the drive's statusword leaves "operation enabled" and never
    # returns to it (judged by python-can).
    if t_fault is not None:
        time.sleep(0.5)
        sws = wire.statuswords_since(t_fault)
        off = [i for i, (_, sw) in enumerate(sws) if not operation_enabled(sw)]
        if expect(case, off, f"no statusword out of operation enabled after the fault ({len(sws)} seen)"):
            first_off = off[0]
            if not unseen:
                expect(case, sws[first_off][0] - t_fault < 2.0,
                       f"the stop came {sws[first_off][0] - t_fault:.2f} s after the fault (limit 2 s)")
            again = [sw for _, sw in sws[first_off:] if operation_enabled(sw)]
            expect(case, not again, "the drive was enabled again after the stop")
            print(f"[{case}] motor stopped: statusword 0x{sws[first_off][1]:04X} "
                  f"{sws[first_off][0] - t_fault:.3f} s after the fault was injected")
    if os.path.exists(os.path.join(session, "session.json")):
        s = check_session_whole(case, session)
        print(f"[{case}] session: {len(s.get('views', []))} views, status {s.get('status')}")
    else:
        expect(case, before_streamon, "no session.json after the fault")
    # The fault gone: resume completes the session.
    if control == "disconnect":
        dev = reload_vivid()
    if rc == 0:
        check_session_whole(case, session, want_views=FAULT_STEPS, want_complete=True)
    elif os.path.exists(os.path.join(session, "session.json")):
        rc, out, dt = run_scan(["--camera", dev, "--config", cfg, "--resume", session])
        print(f"[{case}] resume: exit {rc} in {dt:.1f} s")
        if expect(case, rc == 0, f"resume exit {rc}:\n{out[-3000:]}"):
            check_session_whole(case + " (resumed)", session, want_views=FAULT_STEPS, want_complete=True)
    else:
        rc, out, dt = run_scan(["--camera", dev, "--config", cfg, "--out", session])
        print(f"[{case}] second try: exit {rc} in {dt:.1f} s")
        if expect(case, rc == 0, f"second scan exit {rc}:\n{out[-3000:]}"):
            check_session_whole(case + " (second try)", session, want_views=FAULT_STEPS, want_complete=True)
    return dev


def main():
    dev = vivid_capture_device()
    if not dev:
        print("SKIP: no vivid capture device (the vcan VM loads vivid: tests/vcan/run-vcan-suite)")
        return 77
    print(f"vivid capture device: {dev}")
    cases = os.environ.get("NGARIG_V4L2_CASES", "clean,disconnect,inject_vidioc_qbuf_error,"
                           "inject_fatal_streaming_error,inject_v4l2_buf_flag_error,tolerated_buf_flag_error,"
                           "inject_vidioc_streamon_error")
    work = tempfile.mkdtemp(prefix="ngarig-v4l2-")
    cfg = os.path.join(work, "rig.yaml")
    write_config(cfg)
    cfg_fault = os.path.join(work, "rig-fault.yaml")
    write_config(cfg_fault, steps=FAULT_STEPS)
    wire = Wire()
    drive = subprocess.Popen([ngarig, "--log-level", "warn", "sim", "drive", "--can", iface, "--node", str(NODE)])
    try:
        t0 = time.time()
        for c in cases.split(","):
            c = c.strip()
            if c == "clean":
                clean_scan(dev, work, cfg)
            elif c:
                dev = fault_case(dev, work, cfg_fault, wire, c)
        print(f"{len(cases.split(','))} cases in {time.time() - t0:.1f} s")
    finally:
        vcan_helpers.stop(drive)
        wire.close()
        vcan_helpers.remove_work(work)
    return vcan_helpers.finish(failures)


sys.exit(main())
