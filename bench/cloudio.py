"""Minimal binary PLY / PCD reading and writing with numpy, for the benchmark only.

Reads what the three tools write: PLY `binary_little_endian` (seamflow, Open3D) and PCD
`DATA binary` / `binary_compressed` (PCL; LZF through Open3D when it is installed, else in
pure Python, slow) and `ascii`. Writes xyz-only float32 inputs, so every tool
starts from the same bytes-per-point and no tool carries extra attributes around.

    python3 bench/cloudio.py convert IN.ply OUT.{ply,pcd}   # xyz only
    python3 bench/cloudio.py count FILE                     # points in the header
"""

import sys

import numpy as np

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def read_ply(path):
    """The vertex element as a dict of numpy columns (binary little endian, scalar props)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if not any(l.startswith("format binary_little_endian") for l in header):
        raise ValueError(f"{path}: only binary_little_endian PLY is supported here")
    elements, cur = [], None
    for line in header:
        w = line.split()
        if not w:
            continue
        if w[0] == "element":
            cur = (w[1], int(w[2]), [])
            elements.append(cur)
        elif w[0] == "property":
            if w[1] == "list":
                raise ValueError(f"{path}: list properties before the vertices are unsupported")
            cur[2].append((w[2], "<" + _PLY_TYPES[w[1]]))
    name, count, props = elements[0]
    if name != "vertex":
        raise ValueError(f"{path}: the first element is {name}, not vertex")
    arr = np.frombuffer(data, dtype=np.dtype(props), count=count, offset=end)
    return {k: arr[k] for k, _ in props}


def _lzf_decompress(src, out_len):
    out = bytearray(out_len)
    i = o = 0
    n = len(src)
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:
            ln = ctrl + 1
            out[o:o + ln] = src[i:i + ln]
            i += ln
            o += ln
        else:
            ln = ctrl >> 5
            ref = o - ((ctrl & 0x1F) << 8) - 1
            if ln == 7:
                ln += src[i]
                i += 1
            ref -= src[i]
            i += 1
            ln += 2
            for _ in range(ln):
                out[o] = out[ref]
                o += 1
                ref += 1
    return bytes(out)


def _read_with_open3d(path):
    """xyz and normals through Open3D (C++ LZF), keeping NaN points; None without Open3D."""
    try:
        import open3d as o3d
    except ImportError:
        return None
    pc = o3d.io.read_point_cloud(path, remove_nan_points=False, remove_infinite_points=False)
    p = np.asarray(pc.points)
    out = {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}
    if pc.has_normals():
        n = np.asarray(pc.normals)
        out.update(nx=n[:, 0], ny=n[:, 1], nz=n[:, 2])
    return out


def read_pcd(path):
    """All scalar fields as a dict of numpy columns."""
    with open(path, "rb") as f:
        data = f.read()
    pos, hdr = 0, {}
    while True:
        nl = data.index(b"\n", pos)
        line = data[pos:nl].decode("ascii").strip()
        pos = nl + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        hdr[key] = vals
        if key == "DATA":
            break
    fields, sizes, types = hdr["FIELDS"], hdr["SIZE"], hdr["TYPE"]
    counts = hdr.get("COUNT", ["1"] * len(fields))
    n = int(hdr["POINTS"][0])
    kind = {"F": "f", "I": "i", "U": "u"}
    cols = []
    for f_, s, t, c in zip(fields, sizes, types, counts):
        dt = "<" + kind[t] + s
        cols.append((f_ if f_ != "_" else f"_{len(cols)}", dt, int(c)))
    mode = hdr["DATA"][0]
    if mode == "ascii":
        txt = np.loadtxt(data[pos:].decode("ascii").splitlines(), ndmin=2)
        out, k = {}, 0
        for name, _, c in cols:
            out[name] = txt[:, k] if c == 1 else txt[:, k:k + c]
            k += c
        return out
    if mode == "binary":
        dt = np.dtype([(name, d, (c,)) if c > 1 else (name, d) for name, d, c in cols])
        arr = np.frombuffer(data, dtype=dt, count=n, offset=pos)
        return {name: arr[name] for name, _, _ in cols}
    if mode == "binary_compressed":
        fast = _read_with_open3d(path)
        if fast is not None:
            return fast
        comp, raw = np.frombuffer(data, dtype="<u4", count=2, offset=pos)
        body = _lzf_decompress(data[pos + 8:pos + 8 + int(comp)], int(raw))
        out, off = {}, 0
        for name, d, c in cols:
            sz = np.dtype(d).itemsize * c * n
            a = np.frombuffer(body, dtype=d, count=c * n, offset=off)
            out[name] = a if c == 1 else a.reshape(n, c)
            off += sz
        return out
    raise ValueError(f"{path}: DATA {mode} unsupported")


def read_any(path):
    if path.endswith(".ply"):
        return read_ply(path)
    if path.endswith(".pcd"):
        return read_pcd(path)
    raise ValueError(f"{path}: expected .ply or .pcd")


def xyz(cols):
    return np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)


def normals(cols):
    for names in (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z")):
        if all(n in cols for n in names):
            return np.stack([cols[n] for n in names], axis=1).astype(np.float64)
    raise KeyError("no normals (nx/ny/nz or normal_x/normal_y/normal_z)")


def write_ply_xyz(path, pts):
    pts = np.ascontiguousarray(pts, dtype="<f4")
    with open(path, "wb") as f:
        f.write((
            "ply\nformat binary_little_endian 1.0\n"
            f"element vertex {len(pts)}\n"
            "property float x\nproperty float y\nproperty float z\nend_header\n"
        ).encode("ascii"))
        f.write(pts.tobytes())


def write_pcd_xyz(path, pts):
    pts = np.ascontiguousarray(pts, dtype="<f4")
    n = len(pts)
    with open(path, "wb") as f:
        f.write((
            "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\n"
            "SIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
        ).encode("ascii"))
        f.write(pts.tobytes())


def header_count(path):
    """Points announced in the header (no body read)."""
    with open(path, "rb") as f:
        head = f.read(4096).decode("latin-1")
    for line in head.splitlines():
        w = line.split()
        if path.endswith(".ply") and w[:2] == ["element", "vertex"]:
            return int(w[2])
        if path.endswith(".pcd") and w[:1] == ["POINTS"]:
            return int(w[1])
    raise ValueError(f"{path}: no point count in the header")


def main(argv):
    if argv[:1] == ["convert"] and len(argv) == 3:
        pts = xyz(read_any(argv[1]))
        (write_pcd_xyz if argv[2].endswith(".pcd") else write_ply_xyz)(argv[2], pts)
        print(f"{argv[2]}: {len(pts)} points")
    elif argv[:1] == ["count"] and len(argv) == 2:
        print(header_count(argv[1]))
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main(sys.argv[1:])
