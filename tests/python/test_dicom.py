"""DICOM series (kernel/data/io/dicom.h, through GDCM) on series this file writes with pydicom:
slices sorted by position whatever their file names, spacing from PixelSpacing and the
positions, HU equal to pydicom's rescaled values, an RLE-compressed series read like the
uncompressed one, and tilted, unevenly spaced or inconsistent series refused naming the file."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

import sortlast

pydicom = pytest.importorskip("pydicom")
from pydicom.dataset import FileDataset, FileMetaDataset  # noqa: E402
from pydicom.uid import ExplicitVRLittleEndian, RLELossless, generate_uid  # noqa: E402

ROWS, COLUMNS, SLICES = 12, 10, 6
PIXEL_SPACING = (0.8, 0.7)  # row spacing (y), column spacing (x), mm: DICOM's order
GAP = 2.5


def stored_values(k: int) -> np.ndarray:
    """Slice k's stored values, different in every pixel and slice (int16, rows x columns)."""
    y, x = np.mgrid[0:ROWS, 0:COLUMNS]
    return (37 * k + 11 * y + 3 * x + (x * y) % 7).astype(np.int16)


def write_series(directory: Path, *, positions=None, slope=1.0, intercept=-1024.0,
                 compress=False, shift_x=None, columns=COLUMNS) -> list[Path]:
    """One file per slice, named in reverse position order (the reader must sort)."""
    directory.mkdir(parents=True, exist_ok=True)
    positions = positions if positions is not None else [10.0 + GAP * k for k in range(SLICES)]
    series = generate_uid()
    paths = []
    for k, z in enumerate(positions):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2"  # CT Image Storage
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        path = directory / f"slice-{len(positions) - k:03d}.dcm"
        ds = FileDataset(str(path), {}, file_meta=meta, preamble=b"\0" * 128)
        ds.SOPClassUID = meta.MediaStorageSOPClassUID
        ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
        ds.SeriesInstanceUID = series
        ds.StudyInstanceUID = series
        ds.Modality = "CT"
        ds.PatientName = "Test^Series"
        ds.InstanceNumber = k + 1
        x0 = 0.0 if shift_x is None else shift_x(k)
        ds.ImagePositionPatient = [x0, -5.0, z]
        ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
        ds.PixelSpacing = list(PIXEL_SPACING)
        ds.SliceThickness = GAP
        ds.RescaleSlope = slope
        ds.RescaleIntercept = intercept
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.Rows, ds.Columns = ROWS, columns
        ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
        ds.PixelRepresentation = 1
        values = stored_values(k)[:, :columns]
        ds.PixelData = values.tobytes()
        if compress:
            ds.compress(RLELossless, values)
        ds.save_as(path, enforce_file_format=True)
        paths.append(path)
    return paths


def hu_from_pydicom(directory: Path) -> np.ndarray:
    """pydicom's own reading: slices by position, modality LUT (rescale) applied, [z, y, x]."""
    from pydicom.pixels import apply_modality_lut
    slices = [pydicom.dcmread(p) for p in directory.iterdir()]
    slices.sort(key=lambda d: float(d.ImagePositionPatient[2]))
    return np.stack([apply_modality_lut(d.pixel_array, d) for d in slices])


def test_series_is_sorted_by_position_with_spacing_and_hu(tmp_path):
    write_series(tmp_path / "ct")
    volume = sortlast.open_dataset(str(tmp_path / "ct"))
    assert volume.dims == [COLUMNS, ROWS, SLICES]
    assert volume.spacing == pytest.approx([PIXEL_SPACING[1], PIXEL_SPACING[0], GAP])
    assert volume.voxels.dtype == np.int16
    expected = hu_from_pydicom(tmp_path / "ct")
    assert np.array_equal(volume.voxels, expected.astype(np.int16))
    assert volume.voxels[0, 0, 0] == -1024 and volume.voxels[SLICES - 1, 0, 0] == 37 * 5 - 1024


def test_rle_compressed_series_reads_like_the_uncompressed_one(tmp_path):
    write_series(tmp_path / "plain")
    write_series(tmp_path / "rle", compress=True)
    assert pydicom.dcmread(next((tmp_path / "rle").iterdir())).file_meta.TransferSyntaxUID \
        == RLELossless
    plain = sortlast.open_dataset(str(tmp_path / "plain"))
    rle = sortlast.open_dataset(str(tmp_path / "rle"), format="dicom")
    assert np.array_equal(rle.voxels, plain.voxels)


def test_a_fractional_rescale_gives_float_hu_equal_to_pydicoms(tmp_path):
    write_series(tmp_path / "ct", slope=0.5, intercept=-1000.25)
    volume = sortlast.open_dataset(str(tmp_path / "ct"))
    assert volume.voxels.dtype == np.float32
    assert np.allclose(volume.voxels, hu_from_pydicom(tmp_path / "ct"), rtol=0, atol=1e-4)


def test_tilted_series_is_refused_naming_the_slice(tmp_path):
    paths = write_series(tmp_path / "tilted", shift_x=lambda k: 0.4 * k)
    with pytest.raises(sortlast.UserError, match="a tilted series is not supported") as e:
        sortlast.open_dataset(str(tmp_path / "tilted"))
    assert any(str(p) in str(e.value) for p in paths)


def test_missing_slice_is_refused_as_uneven_spacing(tmp_path):
    positions = [10.0 + GAP * k for k in range(SLICES) if k != 3]
    paths = write_series(tmp_path / "gap", positions=positions)
    with pytest.raises(sortlast.UserError, match=r"unevenly spaced: 5\.0+ mm after") as e:
        sortlast.open_dataset(str(tmp_path / "gap"))
    # The slice after the gap is named: the 4th position, written as slice-002.
    assert f"{paths[3]}: unevenly spaced" in str(e.value)


def test_inconsistent_or_foreign_files_are_refused_naming_them(tmp_path):
    write_series(tmp_path / "mixed")
    odd = write_series(tmp_path / "other", positions=[10.0 + GAP * SLICES], columns=8)[0]
    odd.rename(tmp_path / "mixed" / "zz-narrow.dcm")
    with pytest.raises(sortlast.UserError, match=r"zz-narrow\.dcm: 8x12 pixels"):
        sortlast.open_dataset(str(tmp_path / "mixed"))
    write_series(tmp_path / "notes")
    (tmp_path / "notes" / "README.txt").write_text("not an image")
    with pytest.raises(sortlast.UserError, match=r"README\.txt: not a DICOM image GDCM can read"):
        sortlast.open_dataset(str(tmp_path / "notes"))
    with pytest.raises(sortlast.UserError, match="is not a directory"):
        sortlast.open_dataset(str(tmp_path / "notes" / "README.txt"), format="dicom")


def test_info_describes_a_series(cli, tmp_path):
    write_series(tmp_path / "ct")
    info = subprocess.run([str(cli), "info", str(tmp_path / "ct")], capture_output=True,
                          text=True)
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    assert "dims         10 x 12 x 6 voxels" in lines[1] and "int16" in lines[2]
    assert lines[3].startswith("spacing      0.7 x 0.8 x 2.5 mm")
    assert lines[4] == f"value range  -1024 .. {int(stored_values(SLICES - 1).max()) - 1024}"
