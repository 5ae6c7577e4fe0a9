#!/usr/bin/python3
"""Independent oracle for arteria's mesh and HDF5 IO (meshio 5, h5py, numpy, xml.etree).

  read FILE OUT.json          mesh as meshio sees it (.vtp: own xml.etree reader, meshio 5
                              has no PolyData reader)
  write FILE MODE OUT.json    writes a reference mesh with meshio (MODE: ascii, binary,
                              zlib, vtk42-ascii, vtk42-binary, vtk51-ascii, vtk51-binary) and
                              its content as JSON
  vtkxml FILE OUT.json KIND FORMAT COMPRESS HEADER ORDER
                              hand-encodes a VTK XML file (KIND vtp|vtu, FORMAT ascii|binary|
                              raw|base64 (appended), COMPRESS 0|1, HEADER UInt32|UInt64,
                              ORDER LittleEndian|BigEndian) with python's zlib/base64/struct
  series FILE.h5 OUT.json     h5py view of a surface series and the geometry that its XDMF
                              file resolves to (hyperslabs applied as the XDMF spec says)
  h5 FILE OUT.json            every dataset of an HDF5 file: shape, dtype kind, values; root
                              attributes
  h5write FILE                writes a file with h5py for the reader test
  batch JOBS.txt              runs one of the commands above per line
JSON mesh: {"points": [[x,y,z]...], "cells": {type: [[...]...]}, "point_data": {name:
[values...]}, "cell_data": {name: [values...]} (cell data concatenated over blocks),
"integer": {name: bool}}.
"""
import base64
import json
import struct
import sys
import xml.etree.ElementTree as ET
import zlib

import numpy as np


def mesh_json(points, cells, point_data, cell_data):
    out = {"points": np.asarray(points, dtype=float).tolist(), "cells": {}, "point_data": {},
           "cell_data": {}, "integer": {}}
    for ctype, conn in cells:
        out["cells"].setdefault(ctype, []).extend(np.asarray(conn).astype(int).tolist())
    for name, v in point_data.items():
        v = np.asarray(v)
        out["point_data"][name] = v.reshape(len(v), -1).astype(float).tolist()
        out["integer"][name] = bool(np.issubdtype(v.dtype, np.integer))
    for name, blocks in cell_data.items():
        v = np.concatenate([np.asarray(b).reshape(len(b), -1) for b in blocks])
        out["cell_data"][name] = v.astype(float).tolist()
        out["integer"][name] = bool(np.issubdtype(v.dtype, np.integer))
    return out


def read_vtp(path):
    """Reads PolyData written as inline binary or ascii (what arteria writes)."""
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "PolyData", root.attrib
    assert root.get("byte_order") == "LittleEndian"
    hdr = {"UInt32": "<u4", "UInt64": "<u8"}[root.get("header_type", "UInt32")]
    types = {"Float64": "<f8", "Float32": "<f4", "Int32": "<i4", "Int64": "<i8", "UInt8": "u1"}
    piece = root.find("PolyData/Piece")

    def array(el):
        dtype = np.dtype(types[el.get("type")])
        if el.get("format") == "ascii":
            v = np.array(el.text.split(), dtype=dtype)
        else:
            assert el.get("format") == "binary"
            text = "".join(el.text.split())
            hsize = np.dtype(hdr).itemsize
            hchars = 4 * ((hsize + 2) // 3)
            nbytes = int(np.frombuffer(base64.b64decode(text[:hchars]), hdr)[0])
            v = np.frombuffer(base64.b64decode(text[hchars:]), dtype)
            assert v.nbytes == nbytes, (v.nbytes, nbytes)
        return v.reshape(-1, int(el.get("NumberOfComponents", "1")))

    n_points = int(piece.get("NumberOfPoints"))
    points = array(piece.find("Points/DataArray"))
    assert points.shape == (n_points, 3)
    polys = {a.get("Name"): array(a).ravel() for a in piece.findall("Polys/DataArray")}
    offsets = np.concatenate([[0], polys["offsets"]])
    assert int(piece.get("NumberOfPolys")) == len(polys["offsets"])
    sizes = np.diff(offsets)
    assert np.all(sizes == 3), "only triangles expected"
    tris = polys["connectivity"].reshape(-1, 3)
    pd = {a.get("Name"): array(a) for a in piece.findall("PointData/DataArray")}
    cd = {a.get("Name"): [array(a)] for a in piece.findall("CellData/DataArray")}
    return mesh_json(points, [("triangle", tris)], pd, cd)


class Cursor:
    def __init__(self, data):
        self.b, self.p = data, 0

    def words(self):
        while True:
            end = self.b.index(b"\n", self.p)
            line = self.b[self.p:end].decode().split()
            self.p = end + 1
            if line:
                return line

    def values(self, vtk_type, n, binary):
        dtype = {"double": ">f8", "float": ">f4", "int": ">i4", "vtktypeint64": ">i8"}[vtk_type]
        if binary:
            a = np.frombuffer(self.b, dtype, n, self.p)
            self.p += a.nbytes
            return a
        out = []
        while len(out) < n:
            out += self.words()
        return np.array(out, dtype=np.dtype(dtype).newbyteorder("="))


def read_vtk_polydata(path):
    """Legacy POLYDATA (meshio 5 reads only UNSTRUCTURED_GRID): POINTS, POLYGONS, FIELD data."""
    c = Cursor(open(path, "rb").read())
    assert c.words()[:3] == ["#", "vtk", "DataFile"]
    c.words()
    binary = c.words() == ["BINARY"]
    assert c.words() == ["DATASET", "POLYDATA"]
    points, tris, data, target = None, None, {"POINT_DATA": {}, "CELL_DATA": {}}, None
    while c.p < len(c.b):
        try:
            w = c.words()
        except ValueError:
            break
        if w[0] == "POINTS":
            points = c.values(w[2], 3 * int(w[1]), binary).reshape(-1, 3)
        elif w[0] == "POLYGONS":
            flat = c.values("int", int(w[2]), binary).reshape(-1, 4)
            assert np.all(flat[:, 0] == 3)
            tris = flat[:, 1:]
        elif w[0] in data:
            target = data[w[0]]
        elif w[0] == "FIELD":
            for _ in range(int(w[2])):
                name, comps, tuples, vtype = c.words()
                v = c.values(vtype, int(comps) * int(tuples), binary).reshape(int(tuples), int(comps))
                target[name] = v if vtype != "double" else v.astype(float)
        else:
            raise ValueError("unexpected " + w[0])
    return mesh_json(points, [("triangle", tris)], data["POINT_DATA"],
                     {k: [v] for k, v in data["CELL_DATA"].items()})


def cmd_read(path, out):
    if path.endswith(".vtp"):
        data = read_vtp(path)
    elif path.endswith(".vtk") and b"POLYDATA" in open(path, "rb").read(200):
        data = read_vtk_polydata(path)
    else:
        import meshio
        m = meshio.read(path)
        data = mesh_json(m.points, [(c.type, c.data) for c in m.cells], m.point_data, m.cell_data)
    json.dump(data, open(out, "w"))


def reference_mesh(kind):
    """A unit cube split into 6 tetrahedra (volume) or its 12 boundary triangles (surface)."""
    pts = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float) * 2.5
    pts += np.array([1.25, -3.5, 10.0])
    tets = np.array([[0, 1, 3, 7], [0, 1, 7, 5], [0, 5, 7, 4], [0, 3, 2, 7], [0, 2, 6, 7], [0, 6, 4, 7]])
    tris = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                     [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    cells = tets if kind == "tetra" else tris
    n = len(pts)
    point_data = {"pressure": np.linspace(-1.5, 7.25, n),
                  "velocity": np.arange(3 * n, dtype=float).reshape(n, 3) * 0.125,
                  "node_tag": np.arange(n, dtype=np.int32) * 3 - 4}
    cell_data = {"region": [np.arange(len(cells), dtype=np.int32) % 3 + 1],
                 "stiffness": [np.linspace(0.5, 2.0, len(cells))]}
    return pts, cells, point_data, cell_data


def cmd_write(path, mode, out):
    import meshio
    kind = "tetra" if path.endswith(".vtu") or "tet" in path.rsplit("/", 1)[-1] else "triangle"
    pts, cells, pd, cd = reference_mesh(kind)
    if path.endswith(".stl"):
        pd, cd = {}, {}
    if path.endswith(".ply"):
        cd = {}
        pd = {"pressure": pd["pressure"]}
    mesh = meshio.Mesh(pts, [(kind, cells)], point_data=pd, cell_data=cd)
    if path.endswith(".vtu"):
        if mode == "ascii":
            meshio.write(path, mesh, binary=False)
        elif mode == "binary":
            meshio.write(path, mesh, binary=True, compression=None)
        else:
            meshio.write(path, mesh, binary=True, compression="zlib")
    elif path.endswith(".vtk"):
        from meshio.vtk import _vtk_42, _vtk_51
        version, enc = mode.split("-")
        {"vtk42": _vtk_42, "vtk51": _vtk_51}[version].write(path, mesh, binary=enc == "binary")
    elif path.endswith(".stl") or path.endswith(".ply"):
        meshio.write(path, mesh, binary=mode == "binary")
    json.dump(mesh_json(pts, [(kind, cells)], pd, cd), open(out, "w"))


def cmd_vtkxml(path, out, kind, fmt, compress, header, order):
    compress = compress == "1"
    endian = "<" if order == "LittleEndian" else ">"
    hcode = endian + ("I" if header == "UInt32" else "Q")
    pts, cells, pd, cd = reference_mesh("tetra" if kind == "vtu" else "triangle")
    appended = bytearray()

    def encode(values, vtype, comps=1):
        values = np.ascontiguousarray(values)
        if fmt == "ascii":
            return 'format="ascii">' + " ".join(repr(v) for v in values.ravel().tolist())
        raw = values.astype(np.dtype(vtype).newbyteorder(endian)).tobytes()
        if compress:
            block = 64  # small blocks so several are used
            chunks = [raw[i:i + block] for i in range(0, len(raw), block)] or [b""]
            comp = [zlib.compress(c) for c in chunks]
            last = len(chunks[-1]) if len(chunks[-1]) != block else 0
            head = struct.pack(endian + ("I" if header == "UInt32" else "Q") * (3 + len(comp)),
                               len(comp), block, last, *[len(c) for c in comp])
            body = b"".join(comp)
        else:
            head = struct.pack(hcode, len(raw))
            body = raw
        if fmt == "binary":
            return 'format="binary">' + base64.b64encode(head).decode() + base64.b64encode(body).decode()
        offset = len(appended)
        if fmt == "raw":
            appended.extend(head + body)
        else:
            appended.extend(base64.b64encode(head) + base64.b64encode(body))
        return f'format="appended" offset="{offset}">'

    names = {np.dtype("float64"): "Float64", np.dtype("float32"): "Float32", np.dtype("int32"): "Int32",
             np.dtype("int64"): "Int64", np.dtype("uint8"): "UInt8"}

    def data_array(name, values, comps=1):
        values = np.asarray(values)
        t = names[values.dtype]
        return f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{comps}" ' + \
            encode(values, values.dtype) + "</DataArray>\n"

    def arrays(d):
        s = ""
        for name, v in d.items():
            v = np.asarray(v[0] if isinstance(v, list) else v)
            s += data_array(name, v, 1 if v.ndim == 1 else v.shape[1])
        return s

    n = len(cells)
    offsets = np.arange(1, n + 1, dtype=np.int64) * cells.shape[1]
    body = f'<PointData>{arrays(pd)}</PointData><CellData>{arrays(cd)}</CellData>'
    body += f'<Points>{data_array("Points", pts.astype(np.float32), 3)}</Points>'
    if kind == "vtu":
        body += "<Cells>" + data_array("connectivity", cells.ravel().astype(np.int64)) + \
            data_array("offsets", offsets) + data_array("types", np.full(n, 10, np.uint8)) + "</Cells>"
        piece = f'<Piece NumberOfPoints="{len(pts)}" NumberOfCells="{n}">'
        grid = "UnstructuredGrid"
    else:
        body += "<Polys>" + data_array("connectivity", cells.ravel().astype(np.int32)) + \
            data_array("offsets", offsets.astype(np.int32)) + "</Polys>"
        piece = f'<Piece NumberOfPoints="{len(pts)}" NumberOfVerts="0" NumberOfLines="0" ' \
                f'NumberOfStrips="0" NumberOfPolys="{n}">'
        grid = "PolyData"
    attrs = f'type="{grid}" version="1.0" byte_order="{order}" header_type="{header}"'
    if compress:
        attrs += ' compressor="vtkZLibDataCompressor"'
    doc = f'<?xml version="1.0"?>\n<!-- hand-encoded -->\n<VTKFile {attrs}>\n<{grid}>{piece}{body}</Piece></{grid}>\n'
    data = doc.encode()
    if fmt in ("raw", "base64"):
        data += f'<AppendedData encoding="{fmt}">\n_'.encode() + bytes(appended) + b"\n</AppendedData>\n"
    data += b"</VTKFile>\n"
    open(path, "wb").write(data)
    pts32 = pts.astype(np.float32).astype(float)
    json.dump(mesh_json(pts32, [("tetra" if kind == "vtu" else "triangle", cells)], pd, cd), open(out, "w"))


def cmd_series(h5, out):
    import h5py
    f = h5py.File(h5, "r")
    points, tris, time = f["points"], f["triangles"], f["time"]
    result = {"points_shape": list(points.shape), "points_dtype": points.dtype.str,
              "triangles_shape": list(tris.shape), "triangles_dtype": tris.dtype.str,
              "time_shape": list(time.shape), "time_dtype": time.dtype.str,
              "attrs": {k: (v.decode() if isinstance(v, bytes) else str(v)) for k, v in f.attrs.items()}}
    xdmf = h5[:-3] + ".xdmf"
    root = ET.parse(xdmf).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    (domain,) = root.findall("Domain")
    (collection,) = domain.findall("Grid")
    assert collection.get("GridType") == "Collection" and collection.get("CollectionType") == "Temporal"
    frames = []
    import os
    folder = os.path.dirname(h5)

    def hdf(item):
        assert item.get("Format") == "HDF"
        fname, dset = item.text.strip().split(":")
        data = h5py.File(os.path.join(folder, fname), "r")[dset][...]
        dims = [int(d) for d in item.get("Dimensions").split()]
        assert list(data.shape) == dims, (data.shape, dims)
        return data

    for grid in collection.findall("Grid"):
        assert grid.get("GridType") == "Uniform"
        t = float(grid.find("Time").get("Value"))
        topo = grid.find("Topology")
        assert topo.get("TopologyType") == "Triangle"
        conn = hdf(topo.find("DataItem"))
        assert int(topo.get("NumberOfElements")) == conn.shape[0]
        geo = grid.find("Geometry")
        assert geo.get("GeometryType") == "XYZ"
        slab = geo.find("DataItem")
        assert slab.get("ItemType") == "HyperSlab"
        select, source = slab.findall("DataItem")
        assert select.get("Format") == "XML" and select.get("Dimensions") == "3 3"
        start, stride, count = np.array(select.text.split(), int).reshape(3, 3)
        data = hdf(source)
        index = tuple(slice(b, b + s * c, s) for b, s, c in zip(start, stride, count))
        xyz = data[index]
        assert list(xyz.shape) == [int(d) for d in slab.get("Dimensions").split()]
        frames.append({"time": t, "points": xyz.reshape(-1, 3).tolist(), "triangles": conn.tolist()})
    result["frames"] = frames
    json.dump(result, open(out, "w"))


def cmd_h5(path, out):
    import h5py
    f = h5py.File(path, "r")
    sets = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            sets[name] = {"shape": list(obj.shape), "kind": obj.dtype.kind, "size": obj.dtype.itemsize,
                          "values": np.asarray(obj[...], dtype=float).ravel().tolist()}
    f.visititems(visit)
    attrs = {k: (v.decode() if isinstance(v, bytes) else (v if isinstance(v, str) else float(v)))
             for k, v in f.attrs.items()}
    json.dump({"datasets": sets, "attrs": attrs}, open(out, "w"))


def cmd_h5write(path):
    import h5py
    with h5py.File(path, "w") as f:
        f["grid/u16"] = np.arange(12, dtype=np.uint16).reshape(3, 4)
        f["f32"] = np.array([1.5, -2.25], np.float32)
        f["scalar"] = 7.0
        f.attrs["label"] = "h5py string"
        f.attrs.create("fixed", np.bytes_("fixed-length"))
        f.attrs["spacing"] = 0.75
        f["grid/u16"].attrs["units"] = "mm"


COMMANDS = {"read": cmd_read, "write": cmd_write, "vtkxml": cmd_vtkxml, "series": cmd_series, "h5": cmd_h5,
            "h5write": cmd_h5write}

if __name__ == "__main__":
    if sys.argv[1] == "batch":  # one command per line: python starts once (it is slow to start)
        for line in open(sys.argv[2]):
            if line.strip():
                cmd, *args = line.split()
                COMMANDS[cmd](*args)
    else:
        COMMANDS[sys.argv[1]](*sys.argv[2:])
