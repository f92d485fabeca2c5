"""The augmentation Checking and the crop pose model share: pasting, background photos, light,
occluders and camera noise, each from plain numbers."""

import numpy as np
import pytest

from drwlc.composite.backgrounds import background_crop, load_backgrounds
from drwlc.composite.light import relight, shadow_gain
from drwlc.composite.noise import camera_noise
from drwlc.composite.occluders import blob_mask, occluder_mask, patch_from
from drwlc.composite.paste import Cutout, paste
from drwlc.core.errors import InputError
from drwlc.geometry.boxes import mask_to_box

BLUE, GREEN = (30, 30, 200), (0, 255, 0)


def test_paste_label_matches_pixels_at_the_border():
    canvas = np.zeros((50, 50, 3), np.uint8)
    cut = Cutout(rgb=np.full((10, 20, 3), 200, np.uint8), mask=np.ones((10, 20), bool))
    mask = paste(canvas, cut, 1.0, 40, -4)  # leaves the right and top borders
    assert mask_to_box(mask) == [40.0, 0.0, 10.0, 6.0]
    assert (canvas[mask] == 200).all() and (canvas[~mask] == 0).all()


def test_paste_off_the_canvas_changes_nothing():
    canvas = np.zeros((20, 20, 3), np.uint8)
    cut = Cutout(rgb=np.full((4, 4, 3), 200, np.uint8), mask=np.ones((4, 4), bool))
    assert not paste(canvas, cut, 2.0, 25, 3).any() and not canvas.any()


def test_background_crop_any_size():
    rng = np.random.default_rng(1)
    for shape in [(30, 200, 3), (480, 640, 3), (64, 64, 3)]:
        assert background_crop(np.zeros(shape, np.uint8), 48, rng, 0.5).shape == (48, 48, 3)


def test_relighting_changes_the_object_not_its_shape():
    rgb = np.full((12, 20, 3), BLUE, np.uint8)
    lit = relight(rgb, np.random.default_rng(4), 0.8)
    assert lit.shape == rgb.shape and lit.dtype == np.uint8
    assert not (lit == BLUE).all() and lit.std() > 1.0  # a ramp, not one colour
    assert np.array_equal(relight(rgb, np.random.default_rng(4), 0.0), rgb)


def test_a_shadow_darkens_part_of_the_image_only():
    for seed in range(5):
        gain = shadow_gain(32, np.random.default_rng(seed))
        assert gain.shape == (32, 32) and 0.0 < gain.min() < 0.95 and gain.max() <= 1.0


def test_camera_noise_covers_the_image():
    image = np.full((64, 64, 3), GREEN, np.uint8)
    noisy = camera_noise(image, np.random.default_rng(3), 0.05)
    assert noisy.shape == image.shape and noisy.dtype == np.uint8
    assert (noisy != GREEN).any(-1).mean() > 0.5  # noise everywhere, not only on an object


def test_an_occluder_covers_part_of_the_object_only():
    alpha = np.zeros((32, 32), np.float32)
    alpha[8:24, 6:26] = 1.0
    rng = np.random.default_rng(0)
    for _ in range(20):
        hidden = occluder_mask(32, alpha, rng) & (alpha > 0.5)
        assert 0 < hidden.sum() < (alpha > 0.5).sum()
    assert occluder_mask(32, np.zeros((32, 32)), rng).sum() == 0
    assert blob_mask(5, 7, rng).shape == (5, 7)


def test_a_patch_comes_from_a_photo_or_the_fallback():
    rng = np.random.default_rng(2)
    photo, fallback = np.full((6, 9, 3), 7, np.uint8), np.full((20, 20, 3), 99, np.uint8)
    assert (patch_from([photo], 12, 10, rng, fallback) == 7).all()  # a small photo is stretched to fit
    patch = patch_from([], 12, 10, rng, fallback)
    assert patch.shape == (12, 10, 3) and (patch == 99).all()


def test_unreadable_or_tiny_background_names_the_file(tmp_path):
    from drwlc.core.io import write_png

    good, tiny, broken = tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.png"
    write_png(good, np.zeros((40, 40, 3), np.uint8))
    write_png(tiny, np.zeros((8, 300, 3), np.uint8))
    broken.write_bytes(b"not a png")
    assert load_backgrounds([good], 32, 16)[0].shape == (40, 40, 3)
    assert load_backgrounds([good], 10)[0].shape == (20, 20, 3)  # short side down to 2 x size
    with pytest.raises(InputError, match=r"b.png: background image is 300x8 px, "
                                         r"under check.composite.min_background_px=16"):
        load_backgrounds([good, tiny], 32, 16, "check.composite.min_background_px")
    with pytest.raises(InputError, match=r"c.png: not a readable image"):
        load_backgrounds([good, broken], 32, 16)
