"""Meshes the Python checks write for `ngarig plan --mesh` (shared by tests/planner and tests/firmware_iface)."""


def write_box(path, sx, sy, sz):
    """An sx x sy x sz box (metres) standing on the plate (z from 0), centred on the z axis, as OBJ."""
    v = [(x, y, z) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2) for z in (0.0, sz)]
    # Faces of the 8-vertex box (index = 4 ix + 2 iy + iz), outward.
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    with open(path, "w") as f:
        for p in v:
            f.write("v %.6f %.6f %.6f\n" % p)
        for a, b, c, d in quads:
            f.write("f %d %d %d\nf %d %d %d\n" % (a + 1, b + 1, c + 1, a + 1, c + 1, d + 1))
