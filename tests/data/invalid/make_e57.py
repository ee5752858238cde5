#!/usr/bin/env python3
# Writes the damaged E57 fixtures (e57_*.e57) from tests/data/e57/tiny_spherical.e57 (written by
# `roomtrace convert`); each is damaged in one way and its page checksums are made valid again
# unless the checksum is the damage.
import os, struct

here = os.path.dirname(os.path.abspath(__file__))
src = open(os.path.join(here, "..", "e57", "tiny_spherical.e57"), "rb").read()

def crc32c(data):
    c = 0xFFFFFFFF
    for b in data:
        c ^= b
        for _ in range(8):
            c = (c >> 1) ^ (0x82F63B78 if c & 1 else 0)
    return c ^ 0xFFFFFFFF

def unpage(p):
    return b"".join(p[i:i + 1020] for i in range(0, len(p), 1024))

def repage(l):
    out = b""
    for i in range(0, len(l), 1020):
        page = l[i:i + 1020].ljust(1020, b"\0")
        out += page + struct.pack(">I", crc32c(page))
    return out

def swap(l, a, b):
    assert l.count(a) >= 1, a
    assert len(a) == len(b)
    return l.replace(a, b, 1)

L = unpage(src)
fix = {
    "e57_truncated.e57": src[:2048],
    "e57_page_size.e57": repage(L[:40] + struct.pack("<Q", 2048) + L[48:]),
    "e57_bad_crc.e57": src[:1100] + bytes([src[1100] ^ 0x10]) + src[1101:],
    "e57_bad_xml.e57": repage(swap(L, b"</e57Root>", b"</e57Rooo>")),
    "e57_unknown_type.e57": repage(swap(L, b'type="ScaledInteger"', b'type="ScaledIntegar"')),
    "e57_quaternion.e57": repage(swap(L, b'<w type="Float">1</w>', b'<w type="Float">2</w>')),
    "e57_bytestream.e57": repage(L[:80 + 6] + b"\xff\xff" + L[80 + 8:]),
    "e57_count.e57": repage(swap(L, b'recordCount="24"', b'recordCount="99"')),
}
for name, data in fix.items():
    open(os.path.join(here, name), "wb").write(data)
