"""Rendering through the bindings: the kernel's key properties (tests/cpp/render/test_render.cpp)
and images that share the C++ frame's memory."""

from __future__ import annotations

import gc

import numpy as np
import pytest
from support import ROOT, assert_same_frame, not_empty, shells_tf

import sortlast

DEFAULT_SCENE = str(ROOT / "experiments" / "scenes" / "default.xml")

# Reference settings of the C++ seam test: no termination and no opaque-pixel skipping, so the
# brick decomposition is the only difference.
REFERENCE = dict(termination="off", skip_opaque=False, step=0.37, step_unit="mm", size=(61, 47))


@pytest.mark.parametrize("camera", [
    dict(azimuth=33, elevation=21),
    dict(azimuth=33, elevation=21, distance=6.0, fov=80),  # eye inside the volume
    dict(azimuth=33, elevation=21, projection="orthographic"),
])
def test_bricked_render_equals_one_brick(smooth_volume, camera):
    tf = shells_tf()
    whole, _ = sortlast.render(volume=smooth_volume, transfer_function=tf, brick_size=4096,
                               threads=1, **REFERENCE, **camera)
    assert not_empty(whole)
    for brick in (8, 16, 32):
        bricked, counters = sortlast.render(volume=smooth_volume, transfer_function=tf,
                                            brick_size=brick, threads=2, **REFERENCE, **camera)
        assert counters["bricks_rendered"] > 1
        assert np.max(np.abs(whole - bricked)) <= 1e-5, f"brick size {brick}"


def test_a_renderer_renders_what_render_renders_at_every_frame(smooth_volume):
    settings = dict(volume=smooth_volume, transfer_function=shells_tf(), brick_size=8,
                    step=0.5, step_unit="mm", azimuth=20, elevation=30, size=(80, 64), threads=2)
    expected, want = sortlast.render(**settings)
    want.pop("render_s")
    renderer = sortlast.Renderer(**settings)
    assert renderer.brick_build_s >= 0 and renderer.table_build_s >= 0
    for _ in range(3):
        image, counters = renderer.render()
        assert counters.pop("render_s") > 0
        assert np.array_equal(image, expected) and counters == want
    with pytest.raises(TypeError, match=r"Renderer\(\) got an unexpected keyword argument"):
        sortlast.Renderer(**settings, colour="red")


def test_a_frame_of_a_renderer_at_another_azimuth_and_thread_count_is_that_renderers_frame(
        smooth_volume):
    """render(threads=, azimuth=) changes that frame only: it is the frame of a Renderer built
    with those settings (the other view's image and counters), and the next render() is the
    Renderer's own again."""
    settings = dict(volume=smooth_volume, transfer_function=shells_tf(), brick_size=8,
                    step=0.5, step_unit="mm", azimuth=20, elevation=30, size=(80, 64), threads=1)
    renderer = sortlast.Renderer(**settings)
    own, own_counters = renderer.render()
    turned, turned_counters = sortlast.Renderer(**{**settings, "azimuth": 57.5,
                                                   "threads": 2}).render()
    assert not np.array_equal(turned, own)
    image, counters = renderer.render(threads=2, azimuth=57.5)
    for c in (own_counters, turned_counters, counters):
        c.pop("render_s")
    assert np.array_equal(image, turned) and counters == turned_counters
    again, again_counters = renderer.render()
    again_counters.pop("render_s")
    assert np.array_equal(again, own) and again_counters == own_counters


@pytest.mark.parametrize("bad, message", [
    (dict(threads=0), r"sortlast.Renderer.render: threads: thread count must be >= 1, got 0"),
    (dict(azimuth=float("nan")), r"azimuth: azimuth must be a finite number of degrees"),
    (dict(azimuth=float("inf")), r"azimuth: azimuth must be a finite number of degrees"),
])
def test_a_renderers_frame_refuses_impossible_settings(smooth_volume, bad, message):
    renderer = sortlast.Renderer(volume=smooth_volume, transfer_function=shells_tf(),
                                 brick_size=8, size=(16, 12))
    with pytest.raises(sortlast.UserError, match=message):
        renderer.render(**bad)


def test_a_renderer_builds_its_bricks_once_and_keeps_its_volume():
    voxels = np.ascontiguousarray(np.broadcast_to(
        np.linspace(0.0, 1.0, 24, dtype=np.float32), (20, 22, 24)))
    volume = sortlast.Volume.from_array(voxels, window=(0.0, 1.0))
    settings = dict(transfer_function=shells_tf(), brick_size=8, step=0.5, step_unit="mm",
                    azimuth=20, elevation=30, size=(48, 40), threads=1)
    resident = sortlast.Renderer(volume=volume, **settings)
    streamed = sortlast.Renderer(volume=volume, bricks="streamed", **settings)
    before, _ = resident.render()
    assert not_empty(before)
    volume.voxels[...] = 0.0  # transparent everywhere for shells_tf
    # Resident bricks were read at construction: a renderer that rebuilt them per frame would
    # see the new voxels. Streamed bricks read the volume at every frame, which the renderer
    # keeps alive after the caller lets go of it.
    del volume
    gc.collect()
    again, _ = resident.render()
    assert np.array_equal(again, before)
    now, _ = streamed.render()
    assert not not_empty(now)


def test_a_renderer_on_the_bricks_of_another_renders_what_its_own_bricks_render(smooth_volume):
    settings = dict(volume=smooth_volume, transfer_function=shells_tf(), brick_size=8,
                    step_unit="mm", azimuth=20, elevation=30, size=(80, 64), threads=2)
    owner = sortlast.Renderer(**settings, step=0.5)
    assert owner.brick_build_s > 0
    # Another step and interpolation: the same bricks (their transparency is the function's).
    variant = dict(step=0.3, interpolation="nearest", termination="off")
    sharing = sortlast.Renderer(**settings, **variant, bricks_of=owner)
    assert sharing.brick_build_s == 0
    expected, want = sortlast.Renderer(**settings, **variant).render()
    del owner  # the bricks live on in the renderer that shares them
    gc.collect()
    image, counters = sharing.render()
    want.pop("render_s"), counters.pop("render_s")
    assert not_empty(image)
    assert np.array_equal(image, expected) and counters == want


@pytest.mark.parametrize("change, message", [
    (dict(classification="post"), "another transparency"),
    (dict(transfer_function=sortlast.TransferFunction(
        [(0.0, 0.5, 0.5, 0.5, 0.2), (1.0, 0.5, 0.5, 0.5, 0.2)])), "another transparency"),
    (dict(gradient="int16"), "gradient encodings differ"),
    (dict(brick_size=16), "brick size or ghost differ"),
    (dict(bricks="streamed"), "streamed bricks are not shared"),
    (dict(volume=None), "another volume object"),
])
def test_bricks_of_refuses_bricks_the_renderer_would_not_build(smooth_volume, change, message):
    settings = dict(volume=smooth_volume, transfer_function=shells_tf(), brick_size=8, step=0.5,
                    step_unit="mm", size=(16, 12), threads=1)
    owner = sortlast.Renderer(**settings)
    if change.get("volume", 0) is None:  # the same data, another object
        change = dict(volume=sortlast.Volume.from_array(
            np.array(smooth_volume.voxels), window=smooth_volume.window))
    with pytest.raises(sortlast.UserError, match=f"bricks_of: .*{message}"):
        sortlast.Renderer(**{**settings, **change}, bricks_of=owner)


def test_thread_counts_give_bit_identical_images(smooth_volume):
    dense = sortlast.TransferFunction([(0.30, 0.9, 0.6, 0.3, 0.0), (0.45, 1.0, 0.9, 0.8, 0.9)])
    settings = dict(volume=smooth_volume, transfer_function=dense, brick_size=8, step=0.5,
                    step_unit="mm", azimuth=20, elevation=30, size=(80, 64))
    one, counters = sortlast.render(threads=1, **settings)
    assert counters["early_terminations"] > 0 and counters["rays_skipped_occluded"] > 0
    for threads in (2, 3, 8):
        for _ in range(2):
            many, _ = sortlast.render(threads=threads, **settings)
            assert np.array_equal(one, many), f"{threads} threads"


def test_streamed_bricks_render_the_resident_image(smooth_volume):
    settings = dict(volume=smooth_volume, transfer_function=shells_tf(), brick_size=8,
                    step=0.5, step_unit="mm", azimuth=20, elevation=30, size=(80, 64), threads=2)
    resident, a = sortlast.render(bricks="resident", **settings)
    streamed, b = sortlast.render(bricks="streamed", **settings)
    assert a["bricks_rendered"] > 1 and not_empty(resident)
    assert np.array_equal(resident, streamed)
    a.pop("render_s"), b.pop("render_s")
    assert a == b
    with pytest.raises(sortlast.UserError, match="bricks"):
        sortlast.render(bricks="paged", **settings)


def test_compact_gradients_change_colour_only(smooth_volume):
    # Every encoding by the scalar marcher: the encodings are compared, not the marchers (their
    # work units and float rounding differ).
    settings = dict(volume=smooth_volume, transfer_function=shells_tf(), brick_size=8,
                    step=0.5, step_unit="mm", azimuth=20, elevation=30, size=(64, 48), threads=2,
                    marcher="scalar")
    exact, a = sortlast.render(**settings)
    a.pop("render_s")
    for gradient in ("int16", "octahedral16"):
        image, b = sortlast.render(gradient=gradient, **settings)
        b.pop("render_s")
        assert a == b, gradient
        assert np.array_equal(image[..., 3], exact[..., 3]), gradient
        assert 0 < float(np.abs(image - exact).max()) < 0.1, gradient
    with pytest.raises(sortlast.UserError, match="--gradient"):
        sortlast.render(gradient="int8", **settings)
    # `sortlast info`'s lines: the bytes of the chosen encoding (experiments/accuracy.py's table).
    for gradient, size in {"float32": 17, "int16": 11, "octahedral16": 9}.items():
        assert f"({size} B per stored voxel" in smooth_volume.describe(8, gradient), gradient
    with pytest.raises(sortlast.UserError, match="gradient"):
        smooth_volume.describe(8, "float16")


def test_head_ct_scene_renders_to_numpy_without_a_copy():
    image, counters = sortlast.render(DEFAULT_SCENE, size=(128, 96), threads=2)
    assert image.shape == (96, 128, 4) and image.dtype == np.float32
    assert not_empty(image) and float(image[..., 3].max()) <= 1.0
    assert counters["bricks_rendered"] > 0 and counters["segments"] > 0
    buffer = image.base
    assert isinstance(buffer, sortlast.ImageBuffer)
    assert not image.flags.owndata
    assert image.__array_interface__["data"][0] == buffer.address
    assert (buffer.width, buffer.height) == (128, 96)
    # The array keeps the C++ frame alive on its own.
    copy = image.copy()
    del buffer
    gc.collect()
    assert np.array_equal(image, copy)


def test_render_matches_the_cli(cli, tmp_path):
    import subprocess

    exr = tmp_path / "cli.exr"
    subprocess.run([str(cli), "render", DEFAULT_SCENE, "--size", "64x48", "--threads", "2",
                    "--azimuth", "40", "--out-exr", str(exr)], check=True, capture_output=True)
    image, _ = sortlast.render(DEFAULT_SCENE, size=(64, 48), threads=2, azimuth=40)
    assert_same_frame(image, sortlast.read_exr(str(exr)))


def test_the_cli_renders_each_frame_at_every_thread_count_in_turn(cli, tmp_path):
    """`--threads 1,2`: frame 0 at 1 and 2 threads, then frame 1 (turned) at both; the image
    written is the last frame's, at the last count."""
    import subprocess

    from experiments.bench import benchlib

    exr = tmp_path / "cli.exr"
    argv = [str(cli), "render", DEFAULT_SCENE, "--size", "48x36", "--threads", "1,2",
            "--frames", "2", "--azimuth-increment", "10", "--out-exr", str(exr)]
    done = subprocess.run(argv, check=True, capture_output=True, text=True)
    run = benchlib.parse_sortlast_output(done.stdout, argv, 0.0)
    assert [(f.index, f.threads) for f in run.frames] == [(0, 1), (0, 2), (1, 1), (1, 2)]
    assert [f.index for f in run.timed_at(2)] == [1]
    image, _ = sortlast.render(DEFAULT_SCENE, size=(48, 36), threads=2, azimuth=10)
    assert_same_frame(image, sortlast.read_exr(str(exr)))
    bad = subprocess.run(argv[:5] + ["--threads", "2,0"], capture_output=True, text=True)
    assert bad.returncode != 0 and "--threads" in bad.stderr + bad.stdout


def test_numpy_volume_renders_like_the_same_raw_file(tmp_path):
    rng = np.random.default_rng(5)
    field = np.clip(rng.normal(400, 300, size=(20, 24, 28)), -1000, 2000).astype(np.int16)
    volume = sortlast.Volume.from_array(field, spacing=(1.0, 1.0, 1.5))
    raw = tmp_path / "field.raw"
    field.tofile(raw)
    from_file = sortlast.open_dataset(str(raw), format="raw", dims=(28, 24, 20), type="int16",
                                      spacing=(1.0, 1.0, 1.5))
    assert from_file.window == volume.window
    tf = sortlast.TransferFunction.preset("head-tents")
    a, ca = sortlast.render(volume=volume, transfer_function=tf, size=(40, 30))
    b, cb = sortlast.render(volume=from_file, transfer_function=tf, size=(40, 30))
    ca.pop("render_s"), cb.pop("render_s")  # a time, not a work count
    assert np.array_equal(a, b) and ca == cb and not_empty(a)


def test_generator_dataset_and_overrides():
    tf = sortlast.TransferFunction.isosurfaces([0.5, 0.8, 1.1, 1.4], half_width=0.06,
                                               opacity=0.15)
    image, _ = sortlast.render(dataset="supernova", dataset_options={"size": 32, "seed": 2},
                               transfer_function=tf, size=(32, 24), shading=False,
                               interpolation="nearest")
    assert image.shape == (24, 32, 4) and not_empty(image)


def test_image_files_round_trip(tmp_path):
    image, _ = sortlast.render(DEFAULT_SCENE, size=(32, 24), threads=2)
    sortlast.write_exr(image, str(tmp_path / "a.exr"))
    assert_same_frame(sortlast.read_exr(str(tmp_path / "a.exr")), image)
    sortlast.write_png(image, str(tmp_path / "a.png"))
    assert (tmp_path / "a.png").stat().st_size > 0
    q = sortlast.quantize(image)
    assert q.dtype == np.uint8 and q.shape == (24, 32, 3)
    expected = np.round(np.clip(image[..., :3], 0, 1) * 255).astype(np.uint8)
    assert np.array_equal(q, expected)


PER_SAMPLE_TF = """<?xml version="1.0"?>
<transfer_function unit_length="{unit}" preset="isosurfaces" centres="0.5 0.8 1.1 1.4"
                   half_width="0.06" opacity="0.15"/>
"""


def test_opacity_per_sample_is_opacity_per_step_length(tmp_path):
    """unit_length="sample": each point's opacity is that of one render step, so the image at
    step s is the one of the same points with unit_length s mm, in the kernel and in the
    reference (which integrates at its own, finer, step)."""
    path = tmp_path / "per-sample.xml"
    path.write_text(PER_SAMPLE_TF.format(unit="sample"), encoding="utf-8")
    tf = sortlast.TransferFunction.load(str(path))
    assert tf.per_sample and tf.unit_length_mm is None
    step_mm = 0.3
    per_step = sortlast.TransferFunction.isosurfaces([0.5, 0.8, 1.1, 1.4], half_width=0.06,
                                                     opacity=0.15, unit_length_mm=step_mm)
    scene = dict(dataset="supernova", dataset_options={"size": 24, "seed": 2}, size=(24, 18),
                 shading=False, step=step_mm, step_unit="mm")
    a, _ = sortlast.render(transfer_function=tf, **scene)
    b, _ = sortlast.render(transfer_function=per_step, **scene)
    assert np.array_equal(a, b) and not_empty(a)
    ref_a = sortlast.render_reference(transfer_function=tf, step_voxels=0.25, **scene)
    ref_b = sortlast.render_reference(transfer_function=per_step, step_voxels=0.25, **scene)
    assert np.array_equal(ref_a, ref_b)
    # Per sample is not per millimetre: the same points at 1 mm give another image.
    per_mm = sortlast.TransferFunction.isosurfaces([0.5, 0.8, 1.1, 1.4], half_width=0.06,
                                                   opacity=0.15)
    c, _ = sortlast.render(transfer_function=per_mm, **scene)
    assert not np.array_equal(a, c)


def test_a_unit_length_that_is_neither_a_length_nor_sample_names_the_field(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text(PER_SAMPLE_TF.format(unit="samples"), encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad\.xml:2.*unit_length"):
        sortlast.TransferFunction.load(str(path))
