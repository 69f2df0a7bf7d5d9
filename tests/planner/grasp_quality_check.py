#!/usr/bin/env python3
"""Independent check of axes.json's Ferrari-Canny epsilon (issue #18 item 4).

Runs `ngarig plan --mesh` on a box written here, on the YCB soup can in tests/data (and the YCB meshes
in ../shared/data/ycb when present), then rebuilds every axis's primitive wrenches from its contacts and
the `grasp_quality` block, as docs/nga.md "Grasp quality" defines them, and computes epsilon by brute
force: every six wrenches span a candidate hyperplane n.x = 1; the ones with every wrench on the
origin's side are the hull's facet planes, epsilon the nearest one's distance 1/|n| (0 when a plane has
every wrench on the far side: the origin is outside; 0 when five wrenches span a plane through the
origin with every wrench on one side: the origin is on the hull's surface). No hull library: numpy only, so it shares nothing
with ngarig's Qhull call. Usage: grasp_quality_check.py NGARIG WORKDIR
"""
import itertools
import json
import math
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support", "python"))
from ngarig_test_meshes import write_box  # noqa: E402


def wrenches(axis, q):
    mu, m, a = q["friction"], q["cone_edges"], q["contact_patch_radius_m"]
    c, rho = np.array(q["torque_origin"]), q["torque_length_m"]
    u = np.array(axis["direction"])
    out = []
    for contact in axis["checks"]["contacts"]:
        p = np.array(contact["point"])
        n = -np.array(contact["normal"])  # axes.json gives the outward normal
        n /= np.linalg.norm(n)
        t1 = u - u.dot(n) * n
        assert np.linalg.norm(t1) > 1e-6, "axis parallel to a contact normal: not covered here"
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        for k in range(m):
            th = 2 * math.pi * k / m
            f = n + mu * (math.cos(th) * t1 + math.sin(th) * t2)
            out.append(np.concatenate([f, np.cross(p - c, f) / rho]))
        g = 2.0 / 3.0 * mu * a / rho
        if g > 0:
            out.append(np.concatenate([np.zeros(3), g * n]))
            out.append(np.concatenate([np.zeros(3), -g * n]))
    return np.array(out)


def origin_on_a_facet(w):
    """Some five wrenches span a hyperplane through the origin with every wrench on one side."""
    combos = np.array(list(itertools.combinations(range(len(w)), 5)))
    _, sv, vt = np.linalg.svd(w[combos])  # (C, 5, 6): the last right singular vector is the normal
    normals = vt[sv[:, 4] > 1e-9, 5, :]
    vals = w @ normals.T
    tol = 1e-9
    return bool(np.any(np.all(vals <= tol, axis=0) | np.all(vals >= -tol, axis=0)))


def epsilon_brute_force(w):
    if origin_on_a_facet(w):
        return 0.0  # e.g. a two-finger grasp whose torsion pairs (0, +-g n) put the origin in the hull's surface
    combos = np.array(list(itertools.combinations(range(len(w)), 6)))
    a = w[combos]  # (C, 6, 6)
    det = np.linalg.det(a)
    a = a[np.abs(det) > 1e-12]
    normals = np.linalg.solve(a, np.ones((len(a), 6, 1)))[:, :, 0]  # n . x = 1 through the six
    vals = w @ normals.T  # (points, C)
    tol = 1e-9
    if np.any(np.all(vals >= 1 - tol, axis=0)):
        return 0.0  # a facet plane with every wrench beyond it: the origin is outside
    support = np.all(vals <= 1 + tol, axis=0)
    if not np.any(support):
        return 0.0
    return float(np.min(1.0 / np.linalg.norm(normals[support], axis=1)))


def main():
    ngarig, work = sys.argv[1], sys.argv[2]
    os.makedirs(work, exist_ok=True)
    here = os.path.dirname(os.path.abspath(__file__))
    meshes = []
    box = os.path.join(work, "box.obj")
    write_box(box, 0.12, 0.06, 0.04)
    meshes.append(("box 120x60x40 mm", box, []))
    meshes.append(("box, point contacts", box, ["--option", "contact_patch_radius_m=0"]))
    meshes.append(("box, mu 0.3, 16 edges", box, ["--friction", "0.3", "--option", "quality_cone_edges=16"]))
    meshes.append(("YCB soup can (tests/data)", os.path.join(here, "..", "data", "ycb", "tomato_soup_can.obj"), []))
    shared = os.path.join(here, "..", "..", "..", "shared", "data", "ycb")
    if os.path.isdir(shared):
        for root, _, files in sorted(os.walk(shared)):
            for name in sorted(files):
                if name.endswith(".obj"):
                    meshes.append(("YCB " + os.path.relpath(os.path.join(root, name), shared), os.path.join(root, name), []))
    else:
        print("note: ../shared/data/ycb absent; the box and the soup can only")

    failures, checked, positive = 0, 0, 0
    for label, mesh, extra in meshes:
        out = os.path.join(work, "axes_%d.json" % checked)
        r = subprocess.run([ngarig, "plan", "--mesh", mesh, "--out", out] + extra, capture_output=True, text=True)
        if r.returncode != 0:
            print("FAIL %s: ngarig plan exit %d\n%s" % (label, r.returncode, r.stderr[-2000:]))
            failures += 1
            continue
        doc = json.load(open(out))
        q = doc["grasp_quality"]
        for axis in doc["axes"]:
            mine = axis["checks"]["epsilon"]
            if not axis["checks"]["contacts_found"]:
                ok = mine == 0
                theirs = 0.0
            else:
                theirs = epsilon_brute_force(wrenches(axis, q))
                ok = abs(mine - theirs) <= 1e-6 + 1e-6 * theirs
            checked += 1
            positive += mine > 0
            print("%s %-34s axis %d  closure %-5s  epsilon %.6f  brute force %.6f" %
                  ("ok  " if ok else "FAIL", label, axis["rank"], axis["checks"]["force_closure"], mine, theirs))
            failures += not ok
    # Point contacts on two fingers cannot resist a twist about their line: every such epsilon is 0.
    print("%d axes checked, %d with epsilon > 0, %d failures" % (checked, positive, failures))
    if positive == 0:
        print("FAIL: no axis with a positive epsilon: the comparison proved nothing")
        failures += 1
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
