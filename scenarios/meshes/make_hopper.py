#!/usr/bin/env python3
"""Writes hopper.stl (ASCII) for hopper_3d.toml: a conical hopper, a
cylinder of radius 60 mm from z = 78 mm to z = 250 mm on a cone that
narrows to an orifice of radius 15 mm at z = 0 (half-angle 30 degrees),
48 segments around. Coordinates in metres. Run from this folder:
python3 make_hopper.py"""
import math

K = 48
R, A = 0.06, 0.015
Z_CONE, Z_TOP = 0.078, 0.25


def ring(r, z):
    return [(r * math.cos(2 * math.pi * k / K), r * math.sin(2 * math.pi * k / K), z)
            for k in range(K)]


def band(lo, hi):
    """Two triangles per segment between two rings."""
    out = []
    for k in range(K):
        k1 = (k + 1) % K
        out.append((lo[k], lo[k1], hi[k1]))
        out.append((lo[k], hi[k1], hi[k]))
    return out


tris = band(ring(A, 0.0), ring(R, Z_CONE)) + band(ring(R, Z_CONE), ring(R, Z_TOP))
with open("hopper.stl", "w") as f:
    f.write("solid hopper\n")
    for t in tris:
        # the normal (unused by areia, which computes its own)
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = t
        u, v = (bx - ax, by - ay, bz - az), (cx - ax, cy - ay, cz - az)
        n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
        l = math.sqrt(sum(x * x for x in n))
        f.write("facet normal %.9e %.9e %.9e\nouter loop\n" % tuple(x / l for x in n))
        for p in t:
            f.write("vertex %.9e %.9e %.9e\n" % p)
        f.write("endloop\nendfacet\n")
    f.write("endsolid hopper\n")
print(len(tris), "triangles")
