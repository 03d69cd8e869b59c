#!/usr/bin/env python3
"""Writes small synthetic PNG photos for tests/cli/reconstruct_command.sh with the standard library
only (zlib + the PNG chunk layout): an object (a bright square) on a plain backdrop, as grey
8-bit, RGB 16-bit and RGBA 8-bit files, so the command's photo reader sees each kind of file."""
import struct
import sys
import zlib


def chunk(kind, data):
    body = kind + data
    return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)


def png(path, width, height, colour_type, bit_depth, pixel):
    """pixel(x, y) -> tuple of channel values; colour_type 0 grey, 2 RGB, 6 RGBA."""
    raw = bytearray()
    for y in range(height):
        raw.append(0)  # filter: none
        for x in range(width):
            for v in pixel(x, y):
                raw += struct.pack(">H", v) if bit_depth == 16 else bytes([v])
    header = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) +
                chunk(b"IDAT", zlib.compress(bytes(raw))) + chunk(b"IEND", b""))


def inside(x, y, x0, y0, side):
    return x0 <= x < x0 + side and y0 <= y < y0 + side


def main(folder):
    # Texture inside the square so the crops are not flat.
    tex = lambda x, y: 120 + (x * 37 + y * 53) % 120
    png(f"{folder}/grey.png", 40, 36, 0, 8,
        lambda x, y: (tex(x, y),) if inside(x, y, 8, 6, 20) else (20,))
    png(f"{folder}/deep.png", 44, 44, 2, 16,
        lambda x, y: (257 * tex(x, y), 257 * 90, 257 * 40) if inside(x, y, 10, 12, 22)
        else (257 * 20, 257 * 20, 257 * 20))
    png(f"{folder}/alpha.png", 38, 42, 6, 8,
        lambda x, y: (tex(x, y), 60, 200, 255) if inside(x, y, 5, 9, 24) else (250, 250, 250, 0))


if __name__ == "__main__":
    main(sys.argv[1])
