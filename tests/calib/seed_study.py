#!/usr/bin/env python3
"""The calibration targets over several sensor-noise seeds.

The target tests (tests/calib/calibrate_test.cc) render each sim rig at a fixed seed; one seed's figure can
be lucky or unlucky (issue #19: a 0.069 mm against 0.037 mm comparison was seed noise). This runs them with
NGARIG_CALIB_SEED_OFFSET = 0, 1000, 2000, ... and prints every figure's mean and standard error per test.

  tests/calib/seed_study.py build/release [--seeds 8] [--jobs 2] [--filter 'TurntableCalibration.*Rig*']

A development tool (docs/calibration.md, "Over several seeds"), not part of ctest: 8 seeds of the 9 target
tests take about 4 minutes on 2 cores.
"""
import argparse
import collections
import math
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

FIGURES = [  # (name, regex on one "[calib LABEL] ..." line)
    ("fx error %", re.compile(r"\] fx [-\d.e]+ \(true [-\d.e]+, ([-\d.e]+) %")),
    ("distortion where seen px", re.compile(r"\] observed area: .* distortion effect there ([-\d.e]+) px")),
    ("distortion whole image px", re.compile(r"\] fx .* distortion effect ([-\d.e]+) px;")),
    ("camera position mm", re.compile(r"\] fx .* camera position ([-\d.e]+) mm")),
    ("view angles deg", re.compile(r"\] fx .* angles ([-\d.e]+) deg; RMS")),
    ("RMS px", re.compile(r"\] fx .* RMS ([-\d.e]+) px over")),
    ("jpeg fx %", re.compile(r"\] fx ([-\d.e]+) %, distortion effect over the whole image")),
    ("jpeg distortion whole image px", re.compile(r"distortion effect over the whole image ([-\d.e]+) px")),
]
LABEL = re.compile(r"^\[calib ([^\]]+)\]")


def run(binary, test, offset):
    env = dict(os.environ, NGARIG_CALIB_SEED_OFFSET=str(offset))
    p = subprocess.run([binary, f"--gtest_filter={test}"], env=env, capture_output=True, text=True)
    out = collections.defaultdict(dict)
    for line in p.stdout.splitlines():
        m = LABEL.match(line)
        if not m:
            continue
        for name, rx in FIGURES:
            f = rx.search(line)
            if f:
                out[m.group(1)][name] = float(f.group(1))
    return test, offset, p.returncode, out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("build", help="the build folder, e.g. build/release")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--filter", default="TurntableCalibration.MeetsTheTargets*:TurntableCalibration.ObjectPassAlone*:"
                    "TurntableCalibration.JpegFrames*")
    a = ap.parse_args()
    binary = os.path.join(a.build, "tests", "calib", "calib_calibrate_test")
    tests = subprocess.run([binary, f"--gtest_filter={a.filter}", "--gtest_list_tests"], capture_output=True,
                           text=True, check=True).stdout
    names, suite = [], ""
    for line in tests.splitlines():
        if not line.startswith(" "):
            suite = line.strip()
        elif line.strip():
            names.append(suite + line.strip())
    if not names:
        sys.exit(f"no test matches {a.filter}")
    values = collections.defaultdict(list)
    failed = []
    with ThreadPoolExecutor(a.jobs) as pool:
        for test, offset, rc, out in pool.map(lambda j: run(binary, *j),
                                              [(t, 1000 * s) for s in range(a.seeds) for t in names]):
            if rc != 0:
                failed.append(f"{test} at seed offset {offset}")
            for label, figs in out.items():
                for name, v in figs.items():
                    values[(label, name)].append(v)
    print(f"{'run':32} {'figure':32} {'mean':>10} {'s.e.':>9} {'max':>9}  seeds")
    for (label, name) in sorted(values):
        v = values[(label, name)]
        mean = sum(v) / len(v)
        se = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1) / len(v)) if len(v) > 1 else 0.0
        print(f"{label:32} {name:32} {mean:10.4f} {se:9.4f} {max(v):9.4f}  {len(v)}")
    for f in failed:
        print(f"FAILED: {f} (a target missed at that seed)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
