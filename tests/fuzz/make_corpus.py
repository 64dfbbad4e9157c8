#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets, tests/fuzz/corpus/<target>/: a few small valid
inputs per decoder, each exercising another branch (encodings, endianness, lists, comments, every
link message kind). Run from anywhere; rewrites the files in place. The link_v2 seeds are range-coded
and come from the real encoder instead: build/fuzz/make_link_v2_corpus tests/fuzz/corpus/link_v2."""
import bz2
import json
import os
import struct

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def put(target, name, data):
    d = os.path.join(ROOT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def lzf_literals(data):
    """LZF of data as literal runs (control byte = run length - 1, at most 32 bytes a run)."""
    out = bytearray()
    for i in range(0, len(data), 32):
        run = data[i:i + 32]
        out.append(len(run) - 1)
        out += run
    return bytes(out)


def crc32c(data):
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def message(kind, payload):
    body = struct.pack("<4sHHI", b"GMXL", 1, kind, 12 + len(payload) + 4) + payload
    return body + struct.pack("<I", crc32c(body))


POINTS = [(1.0, 2.0, 0.5, 10.0), (-3.25, 0.0, 1.0, 20.0), (0.0, -1.5, -0.25, 30.0)]
POSE = struct.pack("<7d", 1.0, 2.0, 0.5, 1.0, 0.0, 0.0, 0.0)


def pcd_header(fields, size, type_, count, n, data):
    return (f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {type_}\nCOUNT {count}\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n")


def main():
    # PCD: ascii with a NaN row, binary, binary_compressed (structure of arrays), mixed types.
    rows = "".join(f"{x} {y} {z} {i}\n" for x, y, z, i in POINTS) + "nan nan nan 0\n"
    put("pcd", "ascii.pcd", pcd_header("x y z intensity", "4 4 4 4", "F F F F", "1 1 1 1", 4, "ascii") + rows)
    binary = b"".join(struct.pack("<4f", *p) for p in POINTS)
    put("pcd", "binary.pcd", pcd_header("x y z intensity", "4 4 4 4", "F F F F", "1 1 1 1", 3, "binary").encode() + binary)
    soa = b"".join(struct.pack(f"<{len(POINTS)}f", *[p[a] for p in POINTS]) for a in range(4))
    lzf = lzf_literals(soa)
    put("pcd", "compressed.pcd", pcd_header("x y z intensity", "4 4 4 4", "F F F F", "1 1 1 1", 3,
                                            "binary_compressed").encode() + struct.pack("<II", len(lzf), len(soa)) + lzf)
    mixed = b"".join(struct.pack("<dfhB3B", p[0], p[1], int(p[2] * 4), 7, 1, 2, 3) for p in POINTS)
    put("pcd", "mixed.pcd", pcd_header("x y z ring rgb", "8 4 2 1 1", "F F I U U", "1 1 1 1 3", 3, "binary").encode() + mixed)

    # PLY clouds: ascii with a list, binary little and big endian.
    head = "ply\nformat {} 1.0\ncomment fuzz seed\nelement vertex 3\nproperty float x\nproperty float y\n" \
           "property float z\nproperty float intensity\n{}end_header\n"
    put("ply_cloud", "ascii.ply", head.format("ascii", "property list uchar int extra\n") +
        "".join(f"{x} {y} {z} {i} 2 5 6\n" for x, y, z, i in POINTS))
    put("ply_cloud", "le.ply", head.format("binary_little_endian", "").encode() + binary)
    put("ply_cloud", "be.ply", head.format("binary_big_endian", "").encode() +
        b"".join(struct.pack(">4f", *p) for p in POINTS))

    # XYZ and KITTI.
    put("xyz", "points.xyz", "# x y z\n" + "".join(f"{x} {y} {z} {i}\n" for x, y, z, i in POINTS) + "1,2,3\n\n")
    put("kitti", "points.bin", binary)

    # LZF: 2-byte declared size, then literals and a back reference (copy 6 bytes from 4 back).
    raw = b"abcdabcdab"
    put("lzf", "literals.lzf", struct.pack("<H", len(soa)) + lzf)
    put("lzf", "backref.lzf", struct.pack("<H", len(raw)) + bytes([3]) + b"abcd" + bytes([(4 << 5) | 0, 3]))

    # bzip2: one stream, and two concatenated streams, with 100 kB blocks (BZh1): libbz2 allocates 4
    # bytes per block byte when a block starts, and with 900 kB blocks (BZh9) allocating and poisoning
    # those 3.6 MB under ASan took most of each execution; one BZh9 seed keeps that size in the corpus.
    text = "".join(f"{x} {y} {z}\n" for x, y, z, _ in POINTS).encode()
    put("bzip2", "one.xyz.bz2", bz2.compress(text, compresslevel=1))
    put("bzip2", "two.xyz.bz2", bz2.compress(text, compresslevel=1) + bz2.compress(b"# second stream\n", compresslevel=1))
    put("bzip2", "level9.xyz.bz2", bz2.compress(text, compresslevel=9))

    # Meshes: an OBJ tetrahedron with v/vt/vn corners and negative indices, a PLY tetrahedron.
    put("obj", "tetra.obj", "# tetrahedron\no tetra\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nvt 0 0\n"
        "f 1/1/1 2/1/1 3/1/1\nf 1//1 2//1 4//1\nf -4 -2 -1\nf 2 3 4 1\n")
    tet = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n" \
          "element face 4\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n" \
          "3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n"
    put("ply_mesh", "tetra.ply", tet)
    tet_bin = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
               "property float z\nelement face 2\nproperty list uchar uint vertex_indices\nend_header\n").encode()
    tet_bin += struct.pack("<12f", 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1)
    tet_bin += struct.pack("<B3I", 3, 0, 1, 2) + struct.pack("<B4I", 4, 0, 1, 2, 3)
    put("ply_mesh", "tetra_le.ply", tet_bin)

    # Pose files: KITTI and TUM.
    put("poses", "kitti.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0.5 0 1 0 0 0 0 1 0.25\n")
    put("poses", "tum.txt", "# t x y z qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.1 0.5 0 0 0 0 0.7071067811865476 0.7071067811865476\n")

    # Keyframe JSON.
    comp = [{"weight": 0.25, "mean": [1.0, 2.0, 0.5], "cov": [0.1, 0.01, 0.0, 0.2, 0.0, 0.05]},
            {"weight": 0.75, "mean": [-1.0, 0.0, 1.0], "cov": [0.3, 0.0, 0.02, 0.1, 0.0, 0.1]}]
    kf = {"format": "gmmx-keyframe", "version": 1, "id": 3, "t": 0.5,
          "T_W_S": {"translation": [1.0, 2.0, 0.5], "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]},
          "occupied": {"support": 40, "components": comp}, "free": {"support": 0, "components": []}}
    put("keyframe_json", "keyframe.json", json.dumps(kf, indent=1))

    # Link messages: a keyframe of 2 + 1 components, an OG changeset, a raw scan, and a .gmmx of two.
    def component(w, m):
        return struct.pack("<10f", 0.1, 0.01, 0.0, 0.2, 0.0, 0.05, m[0], m[1], m[2], w)
    keyframe = message(1, struct.pack("<Qd", 7, 1.5) + POSE + struct.pack("<QQII", 40, 20, 2, 1) +
                       component(0.25, (1, 2, 0.5)) + component(0.75, (-1, 0, 1)) + component(1.0, (0, 0, 0)))
    changeset = message(2, struct.pack("<QdfI", 2, 0.25, 0.2, 2) + struct.pack("<8f", 0.1, 0.1, 0.1, 0.85,
                                                                               0.3, 0.1, 0.1, -0.4))
    raw_scan = message(3, struct.pack("<Qd", 9, 0.75) + POSE + struct.pack("<I", 3) +
                       b"".join(struct.pack("<3f", *p[:3]) for p in POINTS))
    put("link", "keyframe.msg", keyframe)
    put("link", "changeset.msg", changeset)
    put("link", "raw_scan.msg", raw_scan)
    put("link", "map.gmmx", keyframe + keyframe)

    # PointCloud2 (fuzz_pointcloud2's layout): x y z float32 little endian, one row; an organised 2 x 2
    # cloud, float64 big endian, padded rows and a NaN point; x y z intensity with a ring field.
    def cloud2(height, width, point_step, row_step, big, fields, data):
        head = struct.pack("<4IBB", height, width, point_step, row_step, 1 if big else 0, len(fields))
        return head + b"".join(struct.pack("<BIBI", name, offset, datatype, 1) for name, offset, datatype in fields) + data
    xyz_f32 = [(0, 0, 7), (1, 4, 7), (2, 8, 7)]
    put("pointcloud2", "xyz_f32.bin", cloud2(1, 3, 12, 36, False, xyz_f32,
                                             b"".join(struct.pack("<3f", *p[:3]) for p in POINTS)))
    nan = float("nan")
    grid = [POINTS[0][:3], POINTS[1][:3], (nan, nan, nan), POINTS[2][:3]]
    rows = [b"".join(struct.pack(">3d", *p) for p in grid[r * 2:r * 2 + 2]) + b"\0" * 8 for r in range(2)]
    put("pointcloud2", "organised_f64_be.bin", cloud2(2, 2, 24, 56, True, [(0, 0, 8), (1, 8, 8), (2, 16, 8)],
                                                      b"".join(rows)))
    ring = b"".join(struct.pack("<4fH", *p, 3) for p in POINTS)
    put("pointcloud2", "intensity_ring.bin", cloud2(1, 3, 18, 54, False, xyz_f32 + [(3, 12, 7), (4, 16, 4)], ring))


if __name__ == "__main__":
    main()
