"""Writes test surfaces for arteria-mesh with meshio (independent of arteria's writers).

usage: mesh_make_surface.py KIND OUT_FILE
KIND: cylinder (R 6, L 24, along z from 0), hole, selfintersect, nonmanifold, bent (tube
radius 4 bent with an axis radius of 6: inner radius of curvature 2 mm), reversed.
"""
import sys

import meshio
import numpy as np


def tube(radius=6.0, length=24.0, segments=128, rows=48, bend=0.0):
    pts = []
    for k in range(rows + 1):
        s = length * k / rows
        for i in range(segments):
            a = 2 * np.pi * i / segments
            x, y = radius * np.cos(a), radius * np.sin(a)
            if bend > 0:
                phi, r = s / bend, bend - x
                pts.append((bend - r * np.cos(phi), y, r * np.sin(phi)))
            else:
                pts.append((x, y, s))
    tri = []
    for k in range(rows):
        for i in range(segments):
            a, b = k * segments + i, k * segments + (i + 1) % segments
            c, d = a + segments, b + segments
            tri += [(a, b, d), (a, d, c)]
    return np.array(pts, float), np.array(tri, np.int64)


def main():
    kind, out = sys.argv[1], sys.argv[2]
    pts, tri = tube()
    if kind == "hole":
        q = 2 * (24 * 128 + 10)
        tri = np.delete(tri, [q, q + 1], axis=0)
    elif kind == "selfintersect":
        pts[24 * 128 + 5] = (-8.0, 0.0, 12.0)
    elif kind == "nonmanifold":
        pts = np.vstack([pts, [[12.0, 0.0, 12.0]]])
        tri = np.vstack([tri, [[24 * 128, 25 * 128, len(pts) - 1]]])
    elif kind == "bent":
        pts, tri = tube(radius=4.0, length=6 * np.pi / 2, segments=64, rows=80, bend=6.0)
    elif kind == "reversed":
        tri = tri[:, [0, 2, 1]]
    elif kind != "cylinder":
        raise SystemExit(f"unknown kind {kind}")
    meshio.write(out, meshio.Mesh(pts, [("triangle", tri)]))


if __name__ == "__main__":
    main()
