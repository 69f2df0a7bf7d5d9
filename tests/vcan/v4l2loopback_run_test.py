#!/usr/bin/env python3
"""The whole rig over kernel interfaces (issue #21, part 2): three processes that talk only through the
kernel - `ngarig sim drive --can IFACE` (the drive), `ngarig sim camera --device /dev/videoN --can
IFACE` (the rendered rig written into v4l2loopback at the angle the drive reports on the bus), and
`ngarig run --can IFACE --camera /dev/videoN` (the one button: scan, calibrate, reconstruct, plan,
export).

Judged against the same run with the rendered camera inside ngarig (`ngarig run --can IFACE --camera
sim`, the same drive process, the same rig) and against the rig's true camera:
- both runs complete (exit 0; 4, a degraded reconstruction, only if the reference is degraded too);
- the camera reads 640x480 BGR3 from the loopback device (`camera` in session.json);
- calibration: fx, fy, cx, cy within 0.1 % of the rig's truth (565, 565, 322.8, 236.9) in both runs,
  the RMS reprojection error within 0.02 px of the reference's;
- reconstruction: one component, the same genus, volume within 3 % and min reprojection IoU within
  0.01 of the reference's;
- the top axis the same axis as the reference's (within 10 degrees; the angle is printed: the panel's
  spread between runs of one scene is issue #18's, a few degrees, not this path's), and the same
  number of axes.

The reference run also exports over CAN (`export: {target: can}`) to `ngarig sim gripper --can IFACE`, a
fourth process, and is held to it: the session's can.log holds the SDO traffic, and the gripper stores
every axis of axes.json in rank order, each direction within the CAN signals' resolution (|cos| >
0.9999). (This was E2eVcan.RunOverCanWithTheDriveAndTheGripperAsProcesses, a run of its own; one run
now checks both, which saves one emulated run in the vcan suite.)

Usage: v4l2loopback_run_test.py <ngarig> [interface]   (exit 0 pass, 1 fail, 77 skip)
"""
import glob
import json
import math
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vcan_helpers  # noqa: E402

ngarig = sys.argv[1]
iface = vcan_helpers.interface_or_skip(sys.argv)

# The default sim rig's camera (sim/include/ngarig/sim/rig.h): the truth the calibrations are held to.
TRUTH = {"fx_px": 565.0, "fy_px": 565.0, "cx_px": 322.8, "cy_px": 236.9}
failures = []


def expect(cond, what):
    if not cond:
        failures.append(what)
    return cond


def loopback_device():
    for name_file in sorted(glob.glob("/sys/class/video4linux/video*/name")):
        with open(name_file) as f:
            if f.read().startswith("Dummy video device"):
                return "/dev/" + os.path.basename(os.path.dirname(name_file))
    return None


def run(args, timeout=900):
    t0 = time.time()
    p = subprocess.run([ngarig, "--log-level", "info"] + args, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr, time.time() - t0


def figures(d):
    with open(os.path.join(d, "calibration", "calibration.json")) as f:
        c = json.load(f)
    with open(os.path.join(d, "reconstruction", "quality.json")) as f:
        q = json.load(f)
    with open(os.path.join(d, "axes.json")) as f:
        a = json.load(f)
    with open(os.path.join(d, "session.json")) as f:
        s = json.load(f)
    return {
        "camera": s["camera"],
        "views": len(s["views"]),
        "rms_px": c["rms_px"],
        "K": {k: c["camera"][k] for k in TRUTH},
        "components": q["mesh"]["components"],
        "genus": q["mesh"]["genus"],
        "volume_m3": q["mesh"]["volume_m3"],
        "iou_min": q["reprojection_iou"]["min"],
        "status": q["status"],
        "axes": [x["direction"] for x in a["axes"]],
    }


def angle_deg(u, v):
    d = abs(sum(a * b for a, b in zip(u, v))) / math.sqrt(sum(a * a for a in u) * sum(b * b for b in v))
    return math.degrees(math.acos(min(1.0, d)))


def check_gripper_export(run_dir, store):
    """The reference run's CAN traffic is in its session, and the gripper process holds its panel."""
    with open(os.path.join(run_dir, "can.log")) as f:
        expect(f") {iface} 601#" in f.read(), "the session's can.log holds no SDO traffic to node 1 (601#)")
    for _ in range(50):
        if os.path.exists(store):
            break
        time.sleep(0.1)
    if not expect(os.path.exists(store), f"ngarig sim gripper stored nothing ({store})"):
        return
    with open(os.path.join(run_dir, "axes.json")) as f:
        axes = json.load(f)["axes"]
    with open(store) as f:
        stored = [json.loads(line) for line in f if line.strip()]
    lines = [line for line in stored if "rank" in line]
    if not expect(len(lines) == len(axes), f"the gripper stored {len(lines)} axes, axes.json has {len(axes)}"):
        return
    for line, a in zip(lines, axes):
        expect(line["rank"] == a["rank"], f"stored rank {line['rank']}, axes.json {a['rank']}")
        if expect("axis" in line, f"stored line without an axis: {line}"):
            dot = abs(sum(x * y for x, y in zip(line["axis"], a["direction"])))
            expect(dot > 0.9999, f"rank {a['rank']}: stored axis {line['axis']} vs {a['direction']} (|cos| {dot:.6f})")
        # Protocol version 2: the grasp quality reaches the controller.
        expect(abs(line.get("epsilon", -1) - a["checks"]["epsilon"]) <= 0.5 / 65535 + 1e-9,
               f"rank {a['rank']}: stored epsilon {line.get('epsilon')} vs {a['checks']['epsilon']}")
    print(f"[reference] the gripper process holds the panel: {len(lines)} axes over CAN")


def main():
    dev = loopback_device()
    if not dev:
        print("SKIP: no v4l2loopback device (the vcan VM loads v4l2loopback when DKMS built it: "
              "apt-get install v4l2loopback-dkms linux-headers-amd64)")
        return 77
    print(f"v4l2loopback device: {dev}")
    work = tempfile.mkdtemp(prefix="ngarig-loopback-")
    cfg = os.path.join(work, "rig.yaml")
    with open(cfg, "w") as f:
        # Generous timeouts (the VM emulates the CPU): a frame appears only once the feeder has
        # rendered the table's new angle, which takes seconds under emulation.
        f.write("camera: {width_px: 640, height_px: 480, fourcc: YUYV, buffer_size: 2, frame_timeout_ms: 60000}\n"
                "drive: {boot_timeout_ms: 20000, sdo_timeout_ms: 1000, heartbeat_consumer_factor: 10, master_heartbeat_period_ms: 100, drive_consumer_factor: 5,"
                " profile_velocity_deg_s: 180, profile_acceleration_deg_s2: 720}\n"
                "export: {target: jsonl}\n")
    cfg_ref = os.path.join(work, "rig-reference.yaml")
    with open(cfg) as f:
        text = f.read()
    with open(cfg_ref, "w") as f:
        f.write(text.replace("export: {target: jsonl}", f"export: {{target: can, interface: {iface}}}"))
    store = os.path.join(work, "gripper_store.jsonl")
    drive = subprocess.Popen([ngarig, "--log-level", "warn", "sim", "drive", "--can", iface])
    gripper = subprocess.Popen([ngarig, "--log-level", "warn", "sim", "gripper", "--can", iface, "--store", store])
    # One renderer thread: the VM has two CPUs, and ngarig's heartbeat must keep its period.
    feeder = subprocess.Popen([ngarig, "--log-level", "info", "sim", "camera", "--device", dev, "--can", iface,
                               "--threads", "1"])
    try:
        # v4l2loopback offers its format to readers once the feeder has written a frame.
        deadline = time.time() + 180
        while True:
            fmts = subprocess.run(["v4l2-ctl", "-d", dev, "--list-formats"], capture_output=True, text=True).stdout
            if "BGR3" in fmts:
                break
            if not expect(feeder.poll() is None, f"ngarig sim camera exited {feeder.poll()}"):
                return 1
            if not expect(time.time() < deadline, "the feeder wrote no frame within 180 s"):
                return 1
            time.sleep(0.5)
        three = os.path.join(work, "loopback")
        rc, out, dt = run(["run", "--can", iface, "--camera", dev, "--config", cfg, "--out", three])
        print(f"[loopback] ngarig run --camera {dev}: exit {rc} in {dt:.0f} s")
        if rc not in (0, 4):
            print(out[-4000:])
        ref = os.path.join(work, "reference")
        rc_ref, out_ref, dt_ref = run(["run", "--can", iface, "--camera", "sim", "--config", cfg_ref, "--out", ref])
        print(f"[reference] ngarig run --camera sim: exit {rc_ref} in {dt_ref:.0f} s")
        if rc_ref not in (0, 4):
            print(out_ref[-4000:])
        expect(rc_ref in (0, 4), f"the reference run exited {rc_ref}")
        expect(rc == 0 or (rc == 4 and rc_ref == 4), f"the loopback run exited {rc} (reference {rc_ref})")
        if failures:
            return 1
        b, a = figures(three), figures(ref)
        for name, f in (("loopback", b), ("reference", a)):
            print(f"[{name}] views {f['views']}, rms {f['rms_px']:.4f} px, K {json.dumps({k: round(v, 3) for k, v in f['K'].items()})}, "
                  f"{f['components']} component(s), genus {f['genus']}, volume {1e6 * f['volume_m3']:.1f} cm3, "
                  f"IoU min {f['iou_min']:.4f}, {len(f['axes'])} axes, reconstruction {f['status']}")
        cam = b["camera"]
        expect(cam.get("backend") == "v4l2" and cam.get("device") == dev, f"camera {cam}")
        expect((cam.get("width_px"), cam.get("height_px"), cam.get("fourcc")) == (640, 480, "BGR3"), f"camera {cam}")
        expect(b["views"] == 20, f"{b['views']} views")
        for name, f in (("loopback", b), ("reference", a)):
            for k, t in TRUTH.items():
                expect(abs(f["K"][k] - t) <= 1e-3 * t, f"{name}: {k} {f['K'][k]:.3f}, truth {t} (limit 0.1 %)")
        expect(abs(b["rms_px"] - a["rms_px"]) <= 0.02, f"rms {b['rms_px']:.4f} vs reference {a['rms_px']:.4f} px")
        expect(b["components"] == 1, f"{b['components']} components")
        expect(b["genus"] == a["genus"], f"genus {b['genus']} vs reference {a['genus']}")
        expect(abs(b["volume_m3"] / a["volume_m3"] - 1) <= 0.03,
               f"volume {b['volume_m3']:.6f} vs reference {a['volume_m3']:.6f} m3 (limit 3 %)")
        expect(b["iou_min"] >= a["iou_min"] - 0.01, f"IoU min {b['iou_min']:.4f} vs reference {a['iou_min']:.4f}")
        expect(len(b["axes"]) == len(a["axes"]), f"{len(b['axes'])} axes vs reference {len(a['axes'])}")
        if b["axes"] and a["axes"]:
            d = angle_deg(b["axes"][0], a["axes"][0])
            print(f"top axis {d:.2f} deg from the reference's (the panel's run-to-run spread: issue #18)")
            expect(d <= 10.0, f"top axis {d:.2f} deg from the reference's: not the same axis (limit 10)")
        check_gripper_export(ref, store)
    finally:
        vcan_helpers.stop(feeder, gripper, drive)
        vcan_helpers.remove_work(work)
    return vcan_helpers.finish(failures)


sys.exit(main())
