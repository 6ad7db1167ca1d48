#!/usr/bin/env python3
"""Writes the glTF fixtures of soltex-mesh (quad.gltf, tetra.glb). Run from this folder.

quad.gltf: one quad (two triangles, normals +z) in an embedded base64 buffer, drawn by node 1
(rotation 90 deg about +y, scale (2, 3, 1)), a child of node 0 (translation (10, 0, 0)).
Node 2 also uses the mesh but is not in the scene, so it must not be loaded.

tetra.glb: a tetrahedron without normals (u32 indices), placed by a column-major node matrix
translating by (0, 5, 0).
"""
import base64, json, math, struct

def pad4(b, fill=b"\0"):
    return b + fill * ((4 - len(b) % 4) % 4)

# quad.gltf
pos = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
nrm = [(0, 0, 1)] * 4
idx = [0, 1, 2, 0, 2, 3]
buf = b"".join(struct.pack("<3f", *p) for p in pos)
buf += b"".join(struct.pack("<3f", *n) for n in nrm)
buf += struct.pack("<6H", *idx)
s = math.sqrt(0.5)
gltf = {
    "asset": {"version": "2.0", "generator": "soltex make_fixtures.py"},
    "scene": 0,
    "scenes": [{"nodes": [0]}],
    "nodes": [
        {"translation": [10, 0, 0], "children": [1]},
        {"rotation": [0, s, 0, s], "scale": [2, 3, 1], "mesh": 0},
        {"mesh": 0},
    ],
    "meshes": [{"name": "quad", "primitives": [
        {"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "mode": 4}]}],
    "buffers": [{"byteLength": len(buf),
                 "uri": "data:application/octet-stream;base64," + base64.b64encode(buf).decode()}],
    "bufferViews": [
        {"buffer": 0, "byteOffset": 0, "byteLength": 48},
        {"buffer": 0, "byteOffset": 48, "byteLength": 48},
        {"buffer": 0, "byteOffset": 96, "byteLength": 12},
    ],
    "accessors": [
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
         "min": [0, 0, 0], "max": [1, 1, 0]},
        {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
        {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
    ],
}
with open("quad.gltf", "w") as f:
    json.dump(gltf, f, indent=1)
    f.write("\n")

# tetra.glb
pos = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
idx = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]
bin_ = b"".join(struct.pack("<3f", *p) for p in pos) + struct.pack("<12I", *idx)
doc = {
    "asset": {"version": "2.0", "generator": "soltex make_fixtures.py"},
    "scenes": [{"nodes": [0]}],
    "nodes": [{"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 5, 0, 1], "mesh": 0}],
    "meshes": [{"name": "tetra", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
    "buffers": [{"byteLength": len(bin_)}],
    "bufferViews": [
        {"buffer": 0, "byteOffset": 0, "byteLength": 48},
        {"buffer": 0, "byteOffset": 48, "byteLength": 48},
    ],
    "accessors": [
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
         "min": [0, 0, 0], "max": [1, 1, 1]},
        {"bufferView": 1, "componentType": 5125, "count": 12, "type": "SCALAR"},
    ],
}
js = pad4(json.dumps(doc).encode(), b" ")
bin_ = pad4(bin_)
total = 12 + 8 + len(js) + 8 + len(bin_)
with open("tetra.glb", "wb") as f:
    f.write(struct.pack("<4sII", b"glTF", 2, total))
    f.write(struct.pack("<I4s", len(js), b"JSON") + js)
    f.write(struct.pack("<I4s", len(bin_), b"BIN\0") + bin_)
