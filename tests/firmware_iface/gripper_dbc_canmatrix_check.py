#!/usr/bin/python3
"""The gripper export's CAN frames, judged by an independent CAN stack.

Plans two objects (a box written here and the YCB soup can in tests/data) with `ngarig plan --mesh`,
a robot frame that is neither the table's nor a pure shift, then `ngarig export --candump` writes the
frames of the transfer. Every frame is decoded by canmatrix (python3-canmatrix, not ngarig's code)
through firmware_iface/gripper.dbc, and held to what axes.json says:

- the frame order of docs/gripper-export.md (PANEL_BEGIN, six parts per axis in rank order,
  PANEL_END) at the node's ids, the sequence counter k mod 256, TransferId, AxisCount, Version, Frame;
- every physical value (position, axis, approach, width, score, eigen-gap, worst contact angle,
  segment length, epsilon, rank weight) within half a step of the DBC's resolution of the axes.json value, and each flag;
- the Crc signal of every frame (CRC-8/SAE-J1850 over id, transfer key and bytes 0..6) and the
  PanelCrc (CRC-16/CCITT-FALSE over bytes 1..6 of the axis frames), both recomputed here.

Usage: gripper_dbc_canmatrix_check.py NGARIG DBC WORKDIR
"""
import contextlib
import io
import json
import os
import subprocess
import sys

import logging

logging.basicConfig(level=logging.ERROR)  # canmatrix logs every format it lacks when imported
with contextlib.redirect_stdout(io.StringIO()):
    import canmatrix
    import canmatrix.formats

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support", "python"))
from ngarig_test_meshes import write_box  # noqa: E402

NODE = 3
TRANSFER_ID = 77


def crc8_sae_j1850(data):
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def crc16_ccitt_false(data, crc=0xFFFF):
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def read_candump(path):
    frames = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            _, iface, body = line.split()
            ident, data = body.split("#")
            frames.append((int(ident, 16), bytes.fromhex(data)))
    return frames


def main():
    ngarig, dbc_path, work = sys.argv[1], sys.argv[2], sys.argv[3]
    os.makedirs(work, exist_ok=True)
    here = os.path.dirname(os.path.abspath(__file__))
    with contextlib.redirect_stdout(io.StringIO()):
        db = canmatrix.formats.loadp_flat(dbc_path)
    by_name = {f.name: f for f in db.frames}
    ids = {f.name: f.arbitration_id.id for f in db.frames}
    # A robot frame turned 30 deg about z and shifted, so robot and table coordinates differ.
    robot = os.path.join(work, "robot_from_table.json")
    with open(robot, "w") as f:
        json.dump({"R": [0.8660254, -0.5, 0, 0.5, 0.8660254, 0, 0, 0, 1], "t": [0.4, -0.1, 0.25]}, f)
    box = os.path.join(work, "box.obj")
    write_box(box, 0.12, 0.06, 0.04)
    meshes = [("box", box), ("YCB soup can", os.path.join(here, "..", "data", "ycb", "tomato_soup_can.obj"))]

    failures = []
    checked_frames = 0
    epsilons = []

    def check(ok, what):
        if not ok:
            failures.append(what)

    for name, mesh in meshes:
        axes_path = os.path.join(work, name.replace(" ", "_") + "_axes.json")
        log_path = os.path.join(work, name.replace(" ", "_") + "_frames.log")
        subprocess.run([ngarig, "--log-level", "error", "plan", "--mesh", mesh, "--robot-from-table", robot,
                        "--out", axes_path], check=True, stdout=subprocess.DEVNULL)
        subprocess.run([ngarig, "--log-level", "error", "export", axes_path, "--candump", log_path, "--node",
                        str(NODE), "--transfer-id", str(TRANSFER_ID)], check=True, stdout=subprocess.DEVNULL)
        axes = json.load(open(axes_path))["axes"]
        frames = read_candump(log_path)
        n = len(axes)
        check(n >= 1, "%s: no axes planned" % name)
        check(len(frames) == 2 + 6 * n, "%s: %d frames for %d axes (want 2 + 6 N)" % (name, len(frames), n))
        order = ["PANEL_BEGIN"] + ["AXIS_POSITION", "AXIS_DIRECTION", "AXIS_APPROACH", "AXIS_QUALITY",
                                   "AXIS_CHECKS", "AXIS_GRASP"] * n + ["PANEL_END"]
        decoded = []
        for k, ((ident, data), want) in enumerate(zip(frames, order)):
            check(ident == ids[want] + NODE - 1, "%s frame %d: id 0x%X, want %s of node %d (0x%X)" %
                  (name, k, ident, want, NODE, ids[want] + NODE - 1))
            check(len(data) == 8, "%s frame %d: %d bytes" % (name, k, len(data)))
            sig = {s: v.raw_value for s, v in by_name[want].decode(data).items()}
            phys = {s: float(v.phys_value) if not isinstance(v.phys_value, str) else v.phys_value
                    for s, v in by_name[want].decode(data).items()}
            check(sig["Seq"] == k % 256, "%s frame %d: Seq %d" % (name, k, sig["Seq"]))
            key = TRANSFER_ID  # every panel message's checksum is keyed by the transfer
            crc = crc8_sae_j1850(bytes([ident & 0xFF, ident >> 8, key]) + data[:7])
            check(sig["Crc"] == crc, "%s frame %d (%s): Crc 0x%02X, recomputed 0x%02X" % (name, k, want, sig["Crc"], crc))
            decoded.append((want, sig, phys))
            checked_frames += 1
        panel_crc = crc16_ccitt_false(b"".join(data[1:7] for _, data in frames[1:-1]))
        for end in (decoded[0], decoded[-1]):
            m, sig, _ = end
            check(sig["TransferId"] == TRANSFER_ID, "%s %s: TransferId %d" % (name, m, sig["TransferId"]))
            check(sig["AxisCount"] == n, "%s %s: AxisCount %d, want %d" % (name, m, sig["AxisCount"], n))
            check(sig["PanelCrc"] == panel_crc, "%s %s: PanelCrc 0x%04X, recomputed 0x%04X" %
                  (name, m, sig["PanelCrc"], panel_crc))
        check(decoded[0][1]["Version"] == 2, "%s: Version %d" % (name, decoded[0][1]["Version"]))
        check(decoded[0][1]["Frame"] == 0, "%s: Frame %d, want 0 (robot)" % (name, decoded[0][1]["Frame"]))

        def near(got, want, step, what):
            check(abs(got - want) <= step / 2 + 1e-12, "%s: %s = %.7f over CAN, %.7f in axes.json (step %g)" %
                  (name, what, got, want, step))

        unit = 1 / 32767
        for i, a in enumerate(axes):
            parts = {m: phys for m, _, phys in decoded[1 + 6 * i:7 + 6 * i]}
            flags = {m: sig for m, sig, _ in decoded[1 + 6 * i:7 + 6 * i]}
            g = a["grasp"]["robot"]
            for c, xyz in enumerate("XYZ"):
                near(parts["AXIS_POSITION"]["Position" + xyz], g["position"][c], 1e-4, "axis %d position %s" % (i + 1, xyz))
                near(parts["AXIS_DIRECTION"]["Axis" + xyz], g["axis"][c], unit, "axis %d axis %s" % (i + 1, xyz))
                near(parts["AXIS_APPROACH"]["Approach" + xyz], g["approach"][c], unit, "axis %d approach %s" % (i + 1, xyz))
            q, ch = parts["AXIS_QUALITY"], parts["AXIS_CHECKS"]
            check(flags["AXIS_QUALITY"]["Rank"] == a["rank"] == i + 1, "%s: axis %d rank %d" % (name, i + 1, flags["AXIS_QUALITY"]["Rank"]))
            near(q["Width"], a["width_m"], 1e-4, "axis %d width" % (i + 1))
            near(q["Score"], a["score_m2"], 1e-6, "axis %d score" % (i + 1))
            near(ch["EigenGap"], a["eigen_gap"], 1e-4, "axis %d eigen-gap" % (i + 1))
            near(ch["WorstContactAngle"], a["checks"]["worst_contact_angle_deg"], 0.05, "axis %d worst contact angle" % (i + 1))
            near(ch["SegmentLength"], a["segment"]["length_m"], 1e-4, "axis %d segment length" % (i + 1))
            near(parts["AXIS_GRASP"]["Epsilon"], a["checks"]["epsilon"], 1 / 65535, "axis %d epsilon" % (i + 1))
            near(parts["AXIS_GRASP"]["RankWeight"], a["rank_weight"], 1e-4, "axis %d rank weight" % (i + 1))
            check(all(b == 0 for b in frames[6 + 6 * i][1][5:7]), "%s: axis %d AXIS_GRASP reserved bytes not 0" % (name, i + 1))
            epsilons.append(a["checks"]["epsilon"])
            for sig_name, value in (("IllDefined", a["ill_defined"]), ("Passed", a["checks"]["passed"]),
                                    ("ContactsFound", a["checks"]["contacts_found"]),
                                    ("ForceClosure", a["checks"]["force_closure"]),
                                    ("WidthOk", a["checks"]["width_ok"]), ("PlateClear", a["checks"]["plate_clear"])):
                check(flags["AXIS_CHECKS"][sig_name] == int(bool(value)), "%s: axis %d %s %d, axes.json %s" %
                      (name, i + 1, sig_name, flags["AXIS_CHECKS"][sig_name], value))
        print("%s: %d axes, %d frames decoded by canmatrix %s through %s" %
              (name, n, len(frames), getattr(canmatrix, "__version__", "?"), os.path.basename(dbc_path)))

    # Not a vacuous comparison: some axes carry a positive epsilon (force-closed grasps).
    check(any(e > 0 for e in epsilons), "no axis with a positive epsilon: the epsilon comparison proved nothing")
    for f in failures:
        print("FAIL " + f)
    print("%d frames checked, %d failures" % (checked_frames, len(failures)))
    return 1 if failures or checked_frames == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
