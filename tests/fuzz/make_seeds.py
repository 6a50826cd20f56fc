#!/usr/bin/env python3
"""Writes the fuzzers' seed corpora (seeds/<harness>/): small valid inputs of every format, plus
the project's own experiment, scene and transfer-function files. Run from anywhere; the seeds are
committed, this script documents how they were made (rerun it after changing it). Regression
inputs found by fuzzing are added by hand as seeds/<harness>/regress-*."""
import gzip
import io
import re
import struct
import tarfile
from pathlib import Path

FUZZ = Path(__file__).resolve().parent
ROOT = FUZZ.parent.parent
SEEDS = FUZZ / "seeds"


def write(harness: str, name: str, data: bytes) -> None:
    folder = SEEDS / harness
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_bytes(data)


def gz(data: bytes) -> bytes:
    # mtime 0: the seeds do not change when the script is rerun.
    return gzip.compress(data, mtime=0)


def ramp(n: int, size: int = 1) -> bytes:
    return bytes((i * 37) & 0xFF for i in range(n * size))


# .dat: uint16 dims, then uint16 voxels.
write("dat", "2x3x4.dat", struct.pack("<3H", 2, 3, 4) + struct.pack("<24H", *range(0, 4096, 171)))
write("dat", "1x1x1.dat", struct.pack("<4H", 1, 1, 1, 4095))

# raw: the harness's layout prefix (fuzz_raw.cpp), then the voxels.
def raw_layout(dims, type_index, big_endian, header, spacing) -> bytes:
    return (struct.pack("<3i", *dims) + bytes([type_index | (4 if big_endian else 0)])
            + struct.pack("<Q", header) + struct.pack("<3f", *spacing))
write("raw", "uint8-4x4x4", raw_layout((4, 4, 4), 0, False, 0, (1, 1, 1)) + ramp(64))
write("raw", "int16-big-2x2x2-header", raw_layout((2, 2, 2), 1, True, 4, (0.5, 1, 2))
      + bytes(4) + ramp(8, 2))
write("raw", "float-2x2x2-nan", raw_layout((2, 2, 2), 3, False, 0, (1, 1, 1))
      + struct.pack("<8f", 0, 0.5, float("nan"), 1, float("inf"), -2, 3, 4))
write("raw", "uint16-3x1x2", raw_layout((3, 1, 2), 2, False, 0, (1, 1, 1)) + ramp(6, 2))

# NRRD: attached raw and gzip, big-endian, space directions, detached (fuzz_nrrd.cpp makes
# detached.raw and detached.raw.gz, 8x8x8 bytes).
write("nrrd", "raw.nrrd", b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nspacings: 1 1 2\n"
      b"encoding: raw\n\n" + ramp(64))
write("nrrd", "gzip.nrrd", b"NRRD0005\n# a comment\ntype: short\ndimension: 3\nsizes: 2 2 2\n"
      b"endian: little\nencoding: gzip\nkey:=value\n\n" + gz(ramp(8, 2)))
write("nrrd", "big-float.nrrd", b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 1\n"
      b"space directions: (0.5,0,0) (0,0.5,0) (0,0,1)\nendian: big\nencoding: raw\n\n"
      + struct.pack(">4f", 0, 1, 2, 3))
write("nrrd", "skip.nrrd", b"NRRD0004\ntype: ushort\ndimension: 3\nsizes: 2 2 2\nendian: little\n"
      b"byte skip: -1\nencoding: raw\n\n" + bytes(5) + ramp(8, 2))
write("nrrd", "detached.nhdr", b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 8 8 8\n"
      b"encoding: raw\ndata file: detached.raw\n")
write("nrrd", "detached-gz.nhdr", b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 8 8 8\n"
      b"encoding: gzip\ndatafile: detached.raw.gz\n")


# NIfTI-1 single file: 348-byte header, 4-byte extension flag, voxels at vox_offset 352.
def nifti(dims, datatype, bitpix, voxels: bytes, endian="<", slope=0.0, inter=0.0,
          units=2) -> bytes:
    h = bytearray(352)
    struct.pack_into(endian + "i", h, 0, 348)
    struct.pack_into(endian + "8h", h, 40, 3, *dims, 1, 1, 1, 1)
    struct.pack_into(endian + "hh", h, 70, datatype, bitpix)
    struct.pack_into(endian + "8f", h, 76, 1, 1, 1.5, 2, 0, 0, 0, 0)
    struct.pack_into(endian + "fff", h, 108, 352.0, slope, inter)
    h[123] = units
    h[344:348] = b"n+1\0"
    return bytes(h) + voxels
write("nifti", "uint8.nii", nifti((4, 4, 4), 2, 8, ramp(64)))
write("nifti", "int16-big-scaled.nii", nifti((2, 2, 2), 4, 16, ramp(8, 2), ">", 2.0, -5.0))
write("nifti", "float.nii", nifti((2, 2, 1), 16, 32, struct.pack("<4f", 0, 1, float("nan"), 3)))
write("nifti", "uint16-um.nii.gz", gz(nifti((2, 2, 2), 512, 16, ramp(8, 2), units=3)))

# gzip streams: compressed, several members, empty, and a plain file (gzread passes it through).
write("gzip", "ramp.gz", gz(ramp(300)))
write("gzip", "two-members.gz", gz(b"first member\n") + gz(ramp(50)))
write("gzip", "empty.gz", gz(b""))
write("gzip", "plain", b"not compressed at all\n")


# .inv3: a gzip tar with main.plist and matrix.dat.
def inv3(shape, dtype, voxels: bytes, filename="matrix.dat", matrix_first=False,
         plain_tar=False) -> bytes:
    def numbers(values, tag):
        return "".join(f"<{tag}>{v}</{tag}>" for v in values)
    plist = ("<?xml version=\"1.0\"?>\n<plist version=\"1.0\"><dict>"
             "<key>matrix</key><dict>"
             f"<key>dtype</key><string>{dtype}</string>"
             f"<key>filename</key><string>{filename}</string>"
             f"<key>shape</key><array>{numbers(shape, 'integer')}</array></dict>"
             f"<key>spacing</key><array>{numbers((0.5, 0.5, 1.5), 'real')}</array>"
             f"<key>scalar_range</key><array>{numbers((0, 200), 'integer')}</array>"
             "</dict></plist>\n").encode()
    out = io.BytesIO()
    with tarfile.open(fileobj=out, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        entries = [("main.plist", plist), (filename, voxels)]
        for name, data in (reversed(entries) if matrix_first else entries):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            info.mtime = 0
            tar.addfile(info, io.BytesIO(data))
    return out.getvalue() if plain_tar else gz(out.getvalue())
write("inv3", "int16.inv3", inv3((2, 3, 4), "int16", ramp(24, 2)))
# libarchive also reads an uncompressed tar: there the fuzzer mutates the plist's text directly.
write("inv3", "uint16-plain-tar.inv3", inv3((2, 2, 3), "uint16", ramp(12, 2), plain_tar=True))
write("inv3", "uint8-matrix-first.inv3", inv3((2, 2, 2), "uint8", ramp(8), "m.dat", True))
write("inv3", "float.inv3", inv3((1, 2, 2), "<f4", struct.pack("<4f", 0, 1, 2, 3)))

# XML: the project's experiments, scenes and transfer functions, with every platform attribute
# pointing at the scratch folder's platform.xml (fuzz_experiment.cpp) and file datasets at
# nothing that exists (the loader only checks that they exist).
xml_sources = (sorted((ROOT / "experiments").glob("*.xml"))
               + sorted((ROOT / "experiments" / "scenes").glob("*.xml"))
               + [ROOT / "tests" / "bad-input" / "files" / n for n in
                  ("valid-experiment.xml", "tf-bad-point.xml", "exp-unclosed.xml",
                   "exp-sweep-unknown-key.xml", "exp-paper-unknown-column.xml")])
for src in xml_sources:
    text = re.sub(r'platform="[^"]*"', 'platform="platform.xml"', src.read_text())
    write("experiment", src.name, text.encode())
