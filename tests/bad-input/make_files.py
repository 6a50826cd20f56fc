#!/usr/bin/env python3
"""Writes the binary files of the bad-input corpus (files/*): small volumes that are wrong in one
way each. Run from anywhere; the files are committed, this script documents how they were made."""
import gzip
import io
import struct
import tarfile
from pathlib import Path

HERE = Path(__file__).resolve().parent / "files"
HERE.mkdir(exist_ok=True)

# raw: 4x4x4 uint8 wants 64 bytes; this has 60 (truncated) and 70 (too long).
(HERE / "short.raw").write_bytes(bytes(60))
(HERE / "long.raw").write_bytes(bytes(70))
# raw float32 2x2x2 with a NaN and with an infinity.
nan = struct.pack("<8f", 0, 0.5, float("nan"), 1, 0, 0, 0, 0)
(HERE / "nan.raw").write_bytes(nan)
(HERE / "inf.raw").write_bytes(struct.pack("<8f", 0, 0.5, float("inf"), 1, 0, 0, 0, 0))
# empty file.
(HERE / "empty.raw").write_bytes(b"")
# NRRD: attached header, gzip payload cut in the middle.
payload = gzip.compress(bytes(range(64)) * 8)
header = (b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 8 8 8\nencoding: gzip\n\n")
(HERE / "truncated.nrrd").write_bytes(header + payload[: len(payload) // 2])
# NRRD with an unknown encoding and one with a missing sizes line.
(HERE / "encoding.nrrd").write_bytes(b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                                     b"encoding: bzip2\n\n" + bytes(8))
(HERE / "nosizes.nrrd").write_bytes(b"NRRD0004\ntype: uint8\ndimension: 3\nencoding: raw\n\n"
                                    + bytes(8))
# NRRD with absurd sizes: would need far more memory than any machine has.
(HERE / "huge.nrrd").write_bytes(b"NRRD0004\ntype: float\ndimension: 3\n"
                                 b"sizes: 100000 100000 100000\nendian: little\nencoding: raw\n\n" + bytes(8))
# NIfTI-1: a 348-byte header with a wrong magic, and one whose data is missing.
def nifti(magic: bytes, dims=(2, 2, 2), datatype=2, bitpix=8) -> bytes:
    h = bytearray(352)
    struct.pack_into("<i", h, 0, 348)
    struct.pack_into("<8h", h, 40, 3, *dims, 1, 1, 1, 1)
    struct.pack_into("<hh", h, 70, datatype, bitpix)
    struct.pack_into("<8f", h, 76, 1, 1, 1, 1, 0, 0, 0, 0)
    struct.pack_into("<f", h, 108, 352.0)
    h[344:348] = magic
    return bytes(h)
(HERE / "magic.nii").write_bytes(nifti(b"xx1\0") + bytes(8))
(HERE / "nodata.nii").write_bytes(nifti(b"n+1\0"))
# Not a gzip file although named .nii.gz.
(HERE / "notgzip.nii.gz").write_bytes(b"this is not gzip data\n")
# beetle .dat: 3 uint16 dims then voxels; dims say 4x4x4 but only 10 voxels follow.
(HERE / "short.dat").write_bytes(struct.pack("<3H", 4, 4, 4) + bytes(20))
# .inv3: not a tar archive.
(HERE / "broken.inv3").write_bytes(b"\x1f\x8bnot really")

# Found by fuzzing (tests/fuzz): headers that got a reader to allocate, or to convert a float to an
# integer out of range, before the file could refuse them.
# gzip data of 100 bytes whose sizes claim 200 MB (fits any machine, so that the gzip bound and not
# the memory check refuses it).
(HERE / "huge-gzip.nrrd").write_bytes(b"NRRD0004\ntype: short\ndimension: 3\nsizes: 1000 1000 100\n"
                                      b"endian: little\nencoding: gzip\n\n"
                                      + gzip.compress(bytes(100), mtime=0))
(HERE / "huge.nii.gz").write_bytes(gzip.compress(nifti(b"n+1\0", (1000, 1000, 100), 4, 16) + bytes(8),
                                                 mtime=0))
# vox_offset 1e30: beyond any file (and beyond uint64).
vox = bytearray(nifti(b"n+1\0") + bytes(8))
struct.pack_into("<f", vox, 108, 1e30)
(HERE / "voxoffset.nii").write_bytes(bytes(vox))
# .inv3 (an uncompressed tar, which libarchive reads too) whose shape is 1e300 voxels.
def tar(entries) -> bytes:
    out = io.BytesIO()
    with tarfile.open(fileobj=out, mode="w", format=tarfile.USTAR_FORMAT) as t:
        for name, data in entries:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            t.addfile(info, io.BytesIO(data))
    return out.getvalue()
plist = (b'<?xml version="1.0"?><plist><dict><key>matrix</key><dict><key>dtype</key>'
         b'<string>uint8</string><key>shape</key><array><integer>1e300</integer>'
         b'<integer>2</integer><integer>2</integer></array></dict></dict></plist>')
(HERE / "shape.inv3").write_bytes(tar([("main.plist", plist), ("matrix.dat", bytes(4))]))
# .inv3 that is an mtree manifest: libarchive would read the files it names from disk (here a
# plist and short.raw, 60 bytes = 5x4x3 uint8, beside it); only tar is an InVesalius project.
(HERE / "mtree-main.plist").write_bytes(
    b'<?xml version="1.0"?><plist><dict><key>matrix</key><dict><key>dtype</key>'
    b'<string>uint8</string><key>shape</key><array><integer>3</integer><integer>4</integer>'
    b'<integer>5</integer></array></dict></dict></plist>')
(HERE / "mtree.inv3").write_bytes(b"#mtree\nmain.plist type=file contents=mtree-main.plist\n"
                                  b"matrix.dat type=file contents=short.raw\n")
# Found by fuzz_inv3: gzip data that libarchive refuses without setting a message (a null
# archive_error_string), which crashed the reader's error path.
(HERE / "nomessage.inv3").write_bytes(bytes.fromhex(
    "1f8b0800000000000203edd3d16e8230140660ae7d0ae303d0a2a0375df14d9613a8ac1954d2768bdeedd157"
    "51603acdae7459f67f21f4f4d09c9e006d489bb8adb5f3d1ddf06099a6dd185c8e7c9965437cccaf56591a4d"
    "79f4006fce930d5b46ff93c8774d3d7d57d6838d0000000000000000000000000000f0a77c0247f30000"))
# Found by fuzz_nrrd: a NUL inside header values (the C library stops reading there, so "10\0..."
# passed as 10), and a detached gzip data file that does not exist, whose sizes were allocated
# before the file was found missing.
(HERE / "nul.nrrd").write_bytes(b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 10\0\0 50000 900\n"
                                b"encoding: raw\n\n" + bytes(8))
(HERE / "missing-gzip-data.nhdr").write_bytes(b"NRRD0004\ntype: short\ndimension: 3\n"
                                              b"sizes: 1000 1000 100\nendian: little\n"
                                              b"encoding: gzip\ndata file: no-such-data.raw.gz\n")
