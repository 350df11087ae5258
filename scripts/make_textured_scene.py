#!/usr/bin/env python3
"""Writes the textured scene's assets, all made here (Apache-2.0, like the
rest of the repository): data/scenes/textured/tiles.png (a floor of
mortared tiles with a little per-tile tint), stripes.png (bands of colour
for the torus), and torus.obj (a torus with normals and texture
coordinates). Pure Python, deterministic; run again only to change them:

    python3 scripts/make_textured_scene.py data/scenes/textured
"""
import math
import os
import struct
import sys
import zlib


def write_png(path, width, height, pixel):
    """8-bit RGB PNG; pixel(x, y) gives (r, g, b) in 0..255."""
    rows = b"".join(b"\x00" + bytes(c for x in range(width) for c in pixel(x, y))
                    for y in range(height))

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data +
                struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    png = (b"\x89PNG\r\n\x1a\n" +
           chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)) +
           chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b""))
    open(path, "wb").write(png)


def tiles(x, y):
    # 4 x 4 tiles of 64 texels, mortar 4 texels wide; each tile's tint from
    # a small integer hash, so that neighbouring tiles differ.
    tx, ty = x // 64, y // 64
    if x % 64 < 4 or y % 64 < 4:
        return (70, 66, 60)
    h = (tx * 73856093 ^ ty * 19349663) % 7
    base = [(200, 170, 130), (185, 150, 110), (210, 190, 150), (170, 140, 100),
            (195, 165, 120), (180, 160, 125), (205, 175, 135)][h]
    return base


def stripes(x, y):
    bands = [(200, 40, 40), (230, 200, 60), (40, 110, 200), (235, 235, 225)]
    return bands[(x // 16) % len(bands)]


def torus(path, major=0.35, minor=0.14, segments=48, rings=24):
    lines = ["# A torus about the y axis, made by scripts/make_textured_scene.py"]
    for i in range(segments + 1):
        u = i / segments
        phi = 2 * math.pi * u
        for j in range(rings + 1):
            v = j / rings
            theta = 2 * math.pi * v
            r = major + minor * math.cos(theta)
            lines.append(f"v {r * math.cos(phi):.6f} {minor * math.sin(theta):.6f} "
                         f"{r * math.sin(phi):.6f}")
            lines.append(f"vn {math.cos(theta) * math.cos(phi):.6f} {math.sin(theta):.6f} "
                         f"{math.cos(theta) * math.sin(phi):.6f}")
            lines.append(f"vt {u * 4:.6f} {v:.6f}")
    row = rings + 1
    for i in range(segments):
        for j in range(rings):
            a = i * row + j + 1
            b, c, d = a + row, a + 1, a + row + 1
            # Counter-clockwise seen from outside.
            lines.append(f"f {a}/{a}/{a} {c}/{c}/{c} {b}/{b}/{b}")
            lines.append(f"f {b}/{b}/{b} {c}/{c}/{c} {d}/{d}/{d}")
    open(path, "w").write("\n".join(lines) + "\n")


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "data/scenes/textured"
    os.makedirs(out, exist_ok=True)
    write_png(os.path.join(out, "tiles.png"), 256, 256, tiles)
    write_png(os.path.join(out, "stripes.png"), 64, 16, stripes)
    torus(os.path.join(out, "torus.obj"))


if __name__ == "__main__":
    main()
