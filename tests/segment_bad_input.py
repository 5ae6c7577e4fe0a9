#!/usr/bin/python3
"""arteria-segment refuses bad input with exit code 2, one line on stderr, and nothing
written: a 3D image where a series is expected, a cylinder outside the image, a
non-manifold template mesh, a missing file, an unknown option, a temporal rank that is not
a count or exceeds frames - 1."""
import os
import shutil
import sys

import meshio
import nibabel
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "oracles"))
from refusals import refusal_failures  # noqa: E402

bin_dir, work = sys.argv[1], sys.argv[2]
tool = os.path.join(bin_dir, "arteria-segment")
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)

affine = np.diag([-1.5, -1.5, 3.0, 1.0])
affine[:3, 3] = [17.25, 17.25, -10.5]  # centred: LPS x, y in ±17.25, z in ±10.5 mm
vol = np.zeros((24, 24, 8, 3), np.float32)
yy, xx = np.mgrid[0:24, 0:24]
vol[(xx - 11.5) ** 2 + (yy - 11.5) ** 2 < 36] = 1.0
series = os.path.join(work, "series.nii.gz")
nibabel.save(nibabel.Nifti1Image(vol, affine), series)
image3d = os.path.join(work, "image3d.nii.gz")
nibabel.save(nibabel.Nifti1Image(vol[..., 0], affine), image3d)
# Three triangles on one edge: non-manifold.
bad_mesh = os.path.join(work, "bad.ply")
meshio.write(bad_mesh, meshio.Mesh(
    np.array([[0, 0, 0], [5, 0, 0], [0, 5, 0], [0, -5, 0], [0, 0, 5]], float),
    [("triangle", np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))]))

inside = "0,0,-6,0,0,6,6"
cases = {
    "3D image as series": ["--series", image3d, "--cylinder", inside],
    "cylinder outside": ["--series", series, "--cylinder", "40,0,-6,40,0,6,6"],
    "cylinder too long": ["--series", series, "--cylinder", "0,0,-6,0,0,60,6"],
    "non-manifold mesh": ["--series", series, "--template-image", image3d, "--template-mesh", bad_mesh],
    "missing file": ["--series", os.path.join(work, "nope.nii.gz"), "--cylinder", inside],
    "bad cylinder text": ["--series", series, "--cylinder", "1,2,3"],
    "no template": ["--series", series],
    "bad temporal rank": ["--series", series, "--cylinder", inside, "--temporal-rank", "two"],
    "temporal rank above frames - 1": ["--series", series, "--cylinder", inside, "--temporal-rank", "3"],
}
failures = refusal_failures(tool, cases, work)
for f in failures:
    print("FAIL:", f, file=sys.stderr)
sys.exit(1 if failures else 0)
