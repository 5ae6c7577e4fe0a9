#!/usr/bin/python3
"""Oracle for distance/label_distance: scipy.ndimage.distance_transform_edt.

usage: sdf_edt.py LABELS.raw NX NY NZ SX SY SZ OUT_UNSIGNED.raw OUT_SIGNED.raw
LABELS.raw: uint8, i fastest (arteria's layout), spacing in mm along i, j, k.
OUT_UNSIGNED: distance from each voxel to the nearest nonzero voxel = edt(labels == 0).
OUT_SIGNED:   edt(labels == 0) - edt(labels != 0) (outside +, inside -). float64, i fastest.
"""
import sys

import numpy as np
from scipy import ndimage

labels_path, nx, ny, nz, sx, sy, sz, out_unsigned, out_signed = sys.argv[1:10]
nx, ny, nz = int(nx), int(ny), int(nz)
sampling = (float(sz), float(sy), float(sx))  # numpy axes are [k, j, i]
labels = np.fromfile(labels_path, dtype=np.uint8).reshape(nz, ny, nx)
inside = labels != 0
outside_dist = ndimage.distance_transform_edt(~inside, sampling=sampling)
inside_dist = ndimage.distance_transform_edt(inside, sampling=sampling)
outside_dist.astype(np.float64).tofile(out_unsigned)
(outside_dist - inside_dist).astype(np.float64).tofile(out_signed)
