#!/usr/bin/env python3
"""Writes the bundled still life: data/still-life.obj, .mtl, its floor
texture (PNG) and camera files. A Cornell-style room (open towards +z) with
a tiled, textured floor, a smooth-shaded glossy sphere, a glass sphere and
a standing mirror. Deterministic: run it again and the files are the same.

    python3 scripts/still-life.py [DATA_DIR]
"""
import json, math, os, struct, sys, zlib

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "data")
H = 0.565773  # half-height of the room (as the Cornell box)
W = 0.573196  # half-width and half-depth

verts, uvs, normals, groups = [], [], [], []  # groups: (object, material, faces)


def vec(a, b):
    return [a[i] - b[i] for i in range(3)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a, b):
    return sum(a[i] * b[i] for i in range(3))


def add_vertex(p, uv=None, n=None):
    verts.append(p)
    vi = len(verts)
    ti = ni = None
    if uv is not None:
        uvs.append(uv)
        ti = len(uvs)
    if n is not None:
        normals.append(n)
        ni = len(normals)
    return (vi, ti, ni)


def quad(obj, mat, corners, facing, uv=None):
    """A quad of four corners (in order round it) whose front faces `facing`."""
    a, b, c = corners[0], corners[1], corners[2]
    if dot(cross(vec(b, a), vec(c, a)), facing) < 0:
        corners = corners[::-1]
        uv = uv[::-1] if uv else None
    ids = [add_vertex(p, uv[k] if uv else None) for k, p in enumerate(corners)]
    groups.append((obj, mat, [ids]))


def sphere(obj, mat, centre, r, rings, segments):
    grid = {}
    for i in range(rings + 1):
        theta = math.pi * i / rings
        for j in range(segments + 1):
            phi = 2 * math.pi * j / segments
            n = [math.sin(theta) * math.cos(phi), math.cos(theta), math.sin(theta) * math.sin(phi)]
            p = [centre[k] + r * n[k] for k in range(3)]
            grid[i, j] = add_vertex(p, None, n)
    faces = []
    for i in range(rings):
        for j in range(segments):
            a, b, c, d = grid[i, j], grid[i + 1, j], grid[i + 1, j + 1], grid[i, j + 1]
            # (a, c, b) runs counter-clockwise seen from outside: θ grows
            # downwards (b below a), φ grows towards d. The triangle with
            # b and c meets the south pole in the last ring, the one with
            # a and d the north pole in the first: those are skipped.
            if i != rings - 1:
                faces.append([a, c, b])
            if i != 0:
                faces.append([a, d, c])
    groups.append((obj, mat, faces))


# The room: walls facing inwards, open towards +z.
fl = [[-W, -H, W], [W, -H, W], [W, -H, -W], [-W, -H, -W]]
quad("floor", "floor", fl, [0, 1, 0], uv=[[0, 0], [3, 0], [3, 3], [0, 3]])
quad("ceiling", "white", [[-W, H, W], [W, H, W], [W, H, -W], [-W, H, -W]], [0, -1, 0])
quad("back", "white", [[-W, -H, -W], [W, -H, -W], [W, H, -W], [-W, H, -W]], [0, 0, 1])
quad("left", "red", [[-W, -H, W], [-W, -H, -W], [-W, H, -W], [-W, H, W]], [1, 0, 0])
quad("right", "green", [[W, -H, W], [W, -H, -W], [W, H, -W], [W, H, W]], [-1, 0, 0])
L = 0.134021
quad("light", "light", [[-L, H - 1e-4, L], [L, H - 1e-4, L], [L, H - 1e-4, -L], [-L, H - 1e-4, -L]], [0, -1, 0])

# A standing mirror across the back right corner, facing the front left:
# it shows the spheres from the side and the red wall.
c, s = math.cos(math.radians(40)), math.sin(math.radians(40))
mx, mz, half, top = 0.33, -0.36, 0.2, 0.25
e = [half * c, 0, half * s]
m = [[mx - e[0], -H + 0.02, mz - e[2]], [mx + e[0], -H + 0.02, mz + e[2]],
     [mx + e[0], top, mz + e[2]], [mx - e[0], top, mz - e[2]]]
quad("mirror", "mirror", m, [-s, 0, c])

sphere("glossy-sphere", "glossy", [-0.24, -H + 0.21, -0.12], 0.21, 24, 48)
sphere("glass-sphere", "glass", [0.18, -H + 0.17, 0.22], 0.17, 24, 48)

with open(os.path.join(out, "still-life.obj"), "w") as f:
    f.write("# Still life in a Cornell-style room (scripts/still-life.py writes it): a tiled,\n"
            "# textured floor (vt), a smooth-shaded glossy sphere and a glass sphere (vn),\n"
            "# a standing mirror, the Cornell box's walls and light. +y is up; the room\n"
            "# is open towards +z.\n")
    f.write("mtllib still-life.mtl\n")
    for p in verts:
        f.write("v %.6f %.6f %.6f\n" % tuple(p))
    for t in uvs:
        f.write("vt %.6f %.6f\n" % tuple(t))
    for n in normals:
        f.write("vn %.6f %.6f %.6f\n" % tuple(n))
    for obj, mat, faces in groups:
        f.write("o %s\nusemtl %s\n" % (obj, mat))
        for face in faces:
            parts = []
            for vi, ti, ni in face:
                parts.append("%d/%s/%s" % (vi, ti or "", ni or "") if (ti or ni) else "%d" % vi)
            f.write("f %s\n" % " ".join(p.replace("//", "//") for p in parts))

with open(os.path.join(out, "still-life.mtl"), "w") as f:
    f.write("""# Still-life materials (docs/FORMAT.md maps every statement).
newmtl white
Kd 0.725 0.710 0.680
illum 1

newmtl red
Kd 0.630 0.065 0.050
illum 1

newmtl green
Kd 0.140 0.450 0.091
illum 1

newmtl light
Kd 0.780 0.780 0.780
Ke 17.0 12.0 4.0
illum 1

# Tiles: the texture times Kd.
newmtl floor
Kd 1 1 1
map_Kd still-life-floor.png
illum 1

# Diffuse blue under a Phong highlight.
newmtl glossy
Kd 0.10 0.22 0.60
Ks 0.30 0.30 0.30
Ns 60
illum 2

newmtl glass
Ni 1.5
Tf 0.98 0.98 0.98
illum 7

newmtl mirror
Kd 0 0 0
Ks 0.92 0.92 0.92
illum 3
""")


def png(path, w, h, rows):
    raw = b"".join(b"\x00" + bytes(r) for r in rows)
    chunk = lambda t, d: struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    data += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(data)


# Floor tiles: 4 × 4 tiles of two woods with dark grout, and grain.
N = 256
rows = []
for y in range(N):
    row = []
    for x in range(N):
        tx, ty = x // 64, y // 64
        gx, gy = x % 64, y % 64
        if gx < 3 or gy < 3:
            rgb = (60, 50, 45)
        else:
            light = (tx + ty) % 2 == 0
            grain = 0.85 + 0.15 * math.sin((gy if light else gx) * 0.9 + 3 * math.sin(0.21 * (gx if light else gy)))
            base = (205, 160, 110) if light else (150, 100, 60)
            rgb = tuple(int(round(v * grain)) for v in base)
        row.extend(rgb)
    rows.append(row)
png(os.path.join(out, "still-life-floor.png"), N, N, rows)

cams = {
    "still-life.camera.json": {"eye": [0.0, 0.0, 2.2], "target": [0.0, -0.05, 0.0]},
    "still-life-oblique.camera.json": {"eye": [-0.38, 0.22, 1.7], "target": [0.08, -0.3, -0.1]},
}
for name, c in cams.items():
    with open(os.path.join(out, name), "w") as f:
        json.dump({"eye": c["eye"], "target": c["target"], "up": [0, 1, 0],
                   "vfov_deg": 39.3, "width": 512, "height": 512}, f, indent=2)
        f.write("\n")
