"""Shared by the vcan suite's python tests (tests/vcan/*_test.py): the skip rules and the ending."""
import os
import shutil
import subprocess
import sys

SKIP = 77  # ctest's SKIP_RETURN_CODE for these tests: the suite reports NOT PASSED


def interface_or_skip(argv, position=2):
    """The CAN interface (argv[position], else $NGARIG_VCAN_IFACE, else vcan0); exits 77 when it is absent."""
    iface = argv[position] if len(argv) > position else os.environ.get("NGARIG_VCAN_IFACE", "vcan0")
    if not os.path.exists(f"/sys/class/net/{iface}"):
        print(f"SKIP: no interface {iface} (run tests/vcan/run-vcan-suite)")
        sys.exit(SKIP)
    return iface


def stop(*procs):
    """SIGTERM, then SIGKILL after 10 s, for each process still running."""
    for p in procs:
        if p is None or p.poll() is not None:
            continue
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def remove_work(work):
    """Removes the test's folder, or keeps it (and says where) with NGARIG_V4L2_KEEP set."""
    if os.environ.get("NGARIG_V4L2_KEEP"):
        print(f"kept {work}")
    else:
        shutil.rmtree(work, ignore_errors=True)


def finish(failures):
    """Prints the failures (or PASS); the exit status."""
    for f in failures:
        print("FAIL:", f)
    if failures:
        return 1
    print("PASS")
    return 0
