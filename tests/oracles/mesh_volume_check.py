"""Independent checks of arteria-mesh outputs on an analytic cylinder (or any tube).

usage: mesh_volume_check.py OUT_DIR --radius R --length L --thickness H --regions K [--axis-start Z0]
       mesh_volume_check.py OUT_DIR --generic   (tube from a phantom: readability + invariants only)

Reads the files with meshio and h5py (not with arteria's readers) and compares with the
analytic volumes, wall thickness and region lengths of a straight tube along z.
"""
import argparse
import json
import os
import sys

import h5py
import meshio
import numpy as np

OUTER_BIT = 1 << 4  # BoundaryTag kOuterWall = 4


def tet_volumes(points, tets):
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)
    print("ok:", msg)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--radius", type=float)
    ap.add_argument("--length", type=float)
    ap.add_argument("--thickness", type=float, default=1.0)
    ap.add_argument("--regions", type=int, default=10)
    ap.add_argument("--axis-start", type=float, default=0.0)
    ap.add_argument("--generic", action="store_true")
    ap.add_argument("--surface-h5", help="input surfaces.h5: compare the fluid volume with its lumen")
    ap.add_argument("--frame", type=int, default=0)
    a = ap.parse_args()

    summary = json.load(open(os.path.join(a.out, "summary.json")))
    fluid = meshio.read(os.path.join(a.out, "fluid.vtu"))
    wall = meshio.read(os.path.join(a.out, "wall.vtu"))
    msh = meshio.read(os.path.join(a.out, "mesh.msh"))
    ft = fluid.get_cells_type("tetra")
    wt = wall.get_cells_type("tetra")
    fv = tet_volumes(fluid.points, ft)
    wv = tet_volumes(wall.points, wt)
    check((fv > 0).all() and (wv > 0).all(), "no inverted elements in fluid.vtu and wall.vtu")
    check(summary["fluid"]["negative_jacobians"] == 0 and summary["wall"]["negative_jacobians"] == 0,
          "summary reports 0 negative Jacobians")
    check(len(ft) == summary["fluid"]["tetrahedra"] and len(wt) == summary["wall"]["tetrahedra"],
          f"element counts match the summary ({len(ft)} fluid, {len(wt)} wall)")

    # Interface: nodes present in both meshes (by global node id) have identical coordinates.
    fid = np.asarray(fluid.point_data["node_id"]).ravel().astype(np.int64)
    wid = np.asarray(wall.point_data["node_id"]).ravel().astype(np.int64)
    shared, fi, wi = np.intersect1d(fid, wid, return_indices=True)
    check(len(shared) == summary["interface_nodes_shared"] and len(shared) > 0,
          f"{len(shared)} interface nodes shared, as in the summary")
    check(np.array_equal(fluid.points[fi], wall.points[wi]), "interface node coordinates coincide exactly")

    # MSH 4.1 through meshio: all tetrahedra, physical groups fluid (1) and regions (101..).
    tets = [(b.data, p) for b, p in zip(msh.cells, msh.cell_data["gmsh:physical"]) if b.type == "tetra"]
    n_msh = sum(len(d) for d, _ in tets)
    check(n_msh == len(ft) + len(wt), f"mesh.msh holds the {n_msh} tetrahedra")
    phys = set(np.concatenate([p for _, p in tets]).tolist())
    check(1 in phys and any(p > 100 for p in phys), f"mesh.msh physical volumes {sorted(phys)}")
    tri_phys = set()
    for b, p in zip(msh.cells, msh.cell_data["gmsh:physical"]):
        if b.type == "triangle":
            tri_phys |= set(p.tolist())
    check(tri_phys == {1, 2, 3, 4, 5, 6}, f"mesh.msh boundary groups {sorted(tri_phys)}")

    with h5py.File(os.path.join(a.out, "mesh.h5"), "r") as h:
        pts = h["points"][...]
        check(h["fluid/tetrahedra"].shape == (len(ft), 4) and h["wall/tetrahedra"].shape == (len(wt), 4),
              "mesh.h5 tetrahedra")
        hv = tet_volumes(pts, h["fluid/tetrahedra"][...].astype(np.int64)).sum()
        check(abs(hv - fv.sum()) < 1e-9 * fv.sum(), "mesh.h5 and fluid.vtu enclose the same volume")
        check(set(np.unique(h["boundary/tag"][...]).tolist()) == {1, 2, 3, 4, 5, 6}, "mesh.h5 boundary tags")

    region = np.asarray(wall.cell_data["region"][0]).ravel()
    K = summary["regions"]
    check(sorted(set(region.tolist())) == list(range(1, K + 1)), f"wall regions 1..{K} all present")
    if a.surface_h5:
        with h5py.File(a.surface_h5, "r") as h:
            p = h["points"][a.frame]
            t = h["triangles"][...].astype(np.int64)
        # Divergence theorem with F = (x - (x.a) a) / 2, a the tube axis: div F = 1 and F is
        # parallel to the end planes, so the open tube's triangles alone give the lumen volume.
        c = p - p.mean(axis=0)
        axis = np.linalg.eigh(c.T @ c)[1][:, 2]
        tri = c[t]
        cen = tri.mean(axis=1)
        n = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        F = 0.5 * (cen - np.outer(cen @ axis, axis))
        v = abs(np.einsum("ij,ij->i", F, n).sum())
        check(abs(fv.sum() - v) < 0.01 * v, f"fluid volume {fv.sum():.1f} within 1% of the input lumen {v:.1f} mm3")
    if a.generic:
        return

    R, L, h = a.radius, a.length, a.thickness
    vf, vw = np.pi * R * R * L, np.pi * ((R + h) ** 2 - R * R) * L
    check(abs(fv.sum() - vf) < 0.01 * vf, f"fluid volume {fv.sum():.2f} within 1% of {vf:.2f} mm3")
    check(abs(wv.sum() - vw) < 0.01 * vw, f"wall volume {wv.sum():.2f} within 1% of {vw:.2f} mm3")

    outer = (np.asarray(wall.point_data["boundary"]).ravel().astype(np.int64) & OUTER_BIT) != 0
    r = np.hypot(wall.points[outer, 0], wall.points[outer, 1])
    t = r - R
    check(np.abs(t - h).max() < 0.02 * h, f"outer-wall radius - R = {t.min():.4f}..{t.max():.4f} mm, h within 2%")

    cz = wall.points[wt].mean(axis=1)[:, 2] - a.axis_start
    vol_k = np.array([wv[region == k].sum() for k in range(1, a.regions + 1)])
    check(K == a.regions, f"{K} regions")
    for k in range(1, K + 1):
        z = cz[region == k]
        lo, hi = L * (k - 1) / K, L * k / K
        if not (abs(z.min() - lo) < 1.0 and abs(z.max() - hi) < 1.0):
            fail(f"region {k} spans z {z.min():.2f}..{z.max():.2f}, expected {lo:.2f}..{hi:.2f}")
    check(np.abs(vol_k - wv.sum() / K).max() < 0.03 * wv.sum() / K,
          f"regions of equal length: volumes {np.round(vol_k, 1).tolist()}")


if __name__ == "__main__":
    main()
