#!/usr/bin/python3
"""nibabel as the independent oracle for arteria's NIfTI IO (core/image_io_test.cpp).

  nifti_oracle.py make DIR      writes NIfTI files with nibabel into DIR and DIR/manifest.json
                                describing, per file, the LPS geometry and the voxel values
                                (DIR/<name>.f64: float64, i fastest) a correct reader must give.
  nifti_oracle.py inspect FILE...  reads each FILE (written by arteria) with nibabel; prints
                                one JSON line per file with shape, dtype, affines, codes, units,
                                intent; writes the voxel values (get_fdata, float64, i fastest)
                                to FILE.f64.

The expected LPS geometry is derived here from nibabel's own affines (sform or qform, as
CONVENTIONS.md picks them) with diag(-1,-1,1), independently of the C++ code.
"""
import json
import struct
import sys

import nibabel as nib
import numpy as np

RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0, 1.0])


def rotation(axis, angle_deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.deg2rad(angle_deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def affine(rot, spacing, origin):
    a = np.eye(4)
    a[:3, :3] = rot @ np.diag(spacing)
    a[:3, 3] = origin
    return a


def lps_geometry(ras_affine, to_mm=1.0):
    lps = RAS_TO_LPS @ ras_affine
    m = lps[:3, :3] * to_mm
    spacing = np.linalg.norm(m, axis=0)
    direction = m / spacing
    return {"origin": list(lps[:3, 3] * to_mm), "spacing": list(spacing),
            "direction": [list(r) for r in direction]}


def dump(values, path):
    np.asarray(values, dtype=np.float64).ravel(order="F").tofile(path)


def patch_float(path, offset, value):
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(struct.pack("<f", value))


def make(out_dir):
    rng = np.random.default_rng(20141001)
    oblique = affine(rotation([1, 2, 3], 27), [0.7, 1.1, 2.5], [-30.0, 12.5, 40.0])
    other = affine(rotation([0, 1, 1], -40), [0.7, 1.1, 2.5], [-25.0, 10.0, 38.0])
    mirrored = affine(rotation([3, -1, 2], 65) @ np.diag([1, 1, -1]), [1.3, 0.9, 3.0], [5.0, -7.0, 2.0])
    sheared = oblique.copy()
    sheared[:3, :3] = sheared[:3, :3] @ np.array([[1, 0.3, 0], [0, 1, 0], [0, 0, 1]])
    cases = []

    def save(name, img, expect_affine, dimension=3, warn=None, to_mm=1.0, times=None,
             components=1, pixel="float32", fmt="nifti1", flip_xy=False):
        path = f"{out_dir}/{name}"
        nib.save(img, path)
        return finish(name, expect_affine, dimension, warn, to_mm, times, components, pixel, fmt, flip_xy)

    def finish(name, expect_affine, dimension=3, warn=None, to_mm=1.0, times=None,
               components=1, pixel="float32", fmt="nifti1", flip_xy=False):
        path = f"{out_dir}/{name}"
        back = nib.load(path)  # nibabel's own reading (scaling included) is the truth
        data = np.asarray(back.get_fdata(), dtype=np.float64)
        if components > 1:
            if flip_xy:  # NIFTI_INTENT_DISPVECT holds RAS vectors
                data = data.copy()
                data[..., 0] *= -1
                data[..., 1] *= -1
            # ours: components fastest, then i, j, k (and frames slowest)
            data = np.moveaxis(data, -1, 0)
        dump(data, path + ".f64")
        case = {"file": name, "size": [int(s) for s in back.shape[:3]] + [1] * (3 - len(back.shape[:3])),
                "dimension": dimension, "components": components, "pixel": pixel, "format": fmt,
                "frames": int(back.shape[3]) if len(back.shape) > 3 else 1,
                "warning": warn, **lps_geometry(expect_affine, to_mm)}
        if times is not None:
            case["times"] = times
        cases.append(case)

    data3 = rng.normal(100, 30, (7, 6, 5)).astype(np.float32)

    img = nib.Nifti1Image(data3, oblique)
    img.set_qform(oblique, 1)
    img.set_sform(oblique, 1)
    save("oblique_both.nii", img, oblique)
    save("oblique_both.nii.gz", img, oblique)

    img = nib.Nifti1Image(data3, other)
    img.set_sform(oblique, 2)
    img.set_qform(other, 1)
    save("disagree.nii.gz", img, oblique, warn="disagree")

    img = nib.Nifti1Image(data3, mirrored)
    img.set_qform(mirrored, 1)
    img.set_sform(oblique, 0)
    save("sform0_qform_mirrored.nii", img, img.get_qform())

    img = nib.Nifti1Image(data3, oblique)
    img.set_sform(sheared, 1)
    img.set_qform(oblique, 1)
    save("sheared_sform.nii", img, img.get_qform(), warn="shear")

    img = nib.Nifti1Image(data3, np.diag([0.7, 1.1, 2.5, 1.0]))
    img.set_sform(None, 0)
    img.set_qform(None, 0)
    save("no_xform.nii", img, np.diag([0.7, 1.1, 2.5, 1.0]), warn="pixdim")

    metres = oblique.copy()
    metres[:3, :] /= 1000.0
    img = nib.Nifti1Image(data3, metres)
    img.set_qform(metres, 1)
    img.set_sform(metres, 1)
    img.header.set_xyzt_units("meter", "sec")
    save("metres.nii", img, metres, to_mm=1000.0)

    for dtype, name in [(np.uint8, "uint8"), (np.int8, "int8"), (np.uint16, "uint16"), (np.int16, "int16"),
                        (np.uint32, "uint32"), (np.int32, "int32"), (np.uint64, "uint64"),
                        (np.int64, "int64"), (np.float64, "float64")]:
        info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else None
        lo, hi = (max(info.min, -1000), min(info.max, 100000)) if info else (-1e6, 1e6)
        raw = rng.integers(lo, hi, (5, 4, 3)).astype(dtype) if info else rng.uniform(lo, hi, (5, 4, 3))
        if info and info.bits <= 16:  # the extremes of the type must survive
            raw.flat[0], raw.flat[1] = info.min, info.max
        img = nib.Nifti1Image(raw, oblique, dtype=dtype)
        img.set_qform(oblique, 1)
        img.set_sform(oblique, 1)
        save(f"dtype_{name}.nii", img, oblique, pixel=name)

    raw = rng.integers(-3000, 3000, (6, 5, 4)).astype(np.int16)
    img = nib.Nifti1Image(raw, oblique, dtype=np.int16)
    img.set_qform(oblique, 1)
    img.set_sform(oblique, 1)
    nib.save(img, f"{out_dir}/scaled_int16.nii")
    patch_float(f"{out_dir}/scaled_int16.nii", 112, 0.5)    # scl_slope
    patch_float(f"{out_dir}/scaled_int16.nii", 116, -10.0)  # scl_inter
    finish("scaled_int16.nii", oblique, pixel="int16")

    hdr = nib.Nifti1Header(endianness=">")
    img = nib.Nifti1Image(raw.astype(">i2"), oblique, header=hdr)
    img.set_qform(oblique, 1)
    img.set_sform(oblique, 1)
    save("big_endian_int16.nii", img, oblique, pixel="int16")

    data4 = rng.integers(0, 2000, (6, 5, 4, 3)).astype(np.int16)
    img = nib.Nifti1Image(data4, oblique, dtype=np.int16)
    img.set_qform(oblique, 1)
    img.set_sform(oblique, 1)
    img.header.set_xyzt_units("mm", "msec")
    img.header["pixdim"][4] = 40.0
    img.header["toffset"] = 100.0
    save("series_msec.nii.gz", img, oblique, times=[0.1, 0.14, 0.18], pixel="int16")

    data2 = rng.normal(0, 1, (8, 6)).astype(np.float32)
    flat = affine(rotation([0, 0, 1], 30), [0.5, 0.8, 4.0], [10.0, 20.0, -5.0])
    img = nib.Nifti1Image(data2, flat)
    img.set_qform(flat, 1)
    img.set_sform(flat, 1)
    save("slice_2d.nii", img, flat, dimension=2)

    vec = rng.normal(0, 2, (5, 4, 3, 1, 3)).astype(np.float32)
    img = nib.Nifti1Image(vec, oblique)
    img.set_qform(oblique, 1)
    img.set_sform(oblique, 1)
    img.header.set_intent("vector")
    save("vector_itk.nii.gz", img, oblique, components=3)
    img.header.set_intent(1006)  # NIFTI_INTENT_DISPVECT
    save("dispvect_ras.nii.gz", img, oblique, components=3, flip_xy=True)

    img = nib.Nifti2Image(data3.astype(np.float64), oblique)
    img.set_qform(oblique, 1)
    img.set_sform(oblique, 1)
    save("nifti2.nii.gz", img, oblique, pixel="float64", fmt="nifti2")

    img = nib.Nifti1Image(np.full((4, 3, 2), np.nan, np.float32), oblique)
    save("all_nan.nii", img, oblique, warn="NaN")

    with open(f"{out_dir}/manifest.json", "w") as f:
        json.dump(cases, f, indent=1)


def inspect(path):
    img = nib.load(path)
    hdr = img.header
    data = np.asarray(img.get_fdata(), dtype=np.float64)
    if data.ndim == 5:  # (x, y, z, t, c) -> components fastest, like arteria's memory layout
        data = np.moveaxis(data, -1, 0)
    dump(data, path + ".f64")
    units = hdr.get_xyzt_units()
    out = {
        "shape": [int(s) for s in img.shape],
        "dtype": str(hdr.get_data_dtype()),
        "nifti_version": 2 if isinstance(img, nib.Nifti2Image) else 1,
        "sform": hdr.get_sform().tolist(), "sform_code": int(hdr["sform_code"]),
        "qform": hdr.get_qform().tolist(), "qform_code": int(hdr["qform_code"]),
        "intent": hdr.get_intent()[0],
        "xyz_units": units[0], "t_units": units[1],
        "pixdim4": float(hdr["pixdim"][4]), "toffset": float(hdr["toffset"]),
        "dim0": int(hdr["dim"][0]),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("make", "inspect") or (sys.argv[1] == "make" and len(sys.argv) != 3):
        sys.exit(__doc__)
    for arg in sys.argv[2:]:
        (make if sys.argv[1] == "make" else inspect)(arg)
