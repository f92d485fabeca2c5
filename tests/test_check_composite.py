"""Composites: the pasted object's label matches its pixels in the composite, to the pixel."""

import dataclasses

import numpy as np
import pytest

from drwlc.boxes import mask_to_box
from drwlc.check.composite import CompositeConfig, Cutout, background_crop, compose, cut_out, paste, relight
from drwlc.config import from_params
from drwlc.errors import InputError


def render_with_car(size=64):
    """A white render with a dark 'object' (a blue rectangle plus a dark wheel) and its alpha."""
    rgb = np.full((size, size, 3), 255, np.uint8)
    alpha = np.zeros((size, size), np.float32)
    rgb[20:40, 15:45] = (30, 30, 200)
    rgb[38:44, 18:24] = (20, 20, 20)
    alpha[20:40, 15:45] = 1.0
    alpha[38:44, 18:24] = 1.0
    return rgb, alpha


@pytest.mark.parametrize("method", ["morphology", "alpha"])
def test_cut_out_keeps_the_object_inside_rect_only(method):
    rgb, alpha = render_with_car()
    rgb[2:5, 2:5] = 0  # a dark speck outside Rect is not part of the object
    cut = cut_out(rgb, [12, 18, 36, 28], CompositeConfig(mask=method), alpha)
    assert cut.rgb.shape[:2] == cut.mask.shape == (28, 36)
    # Rect starts at (12, 18): the object occupies x 15..44, y 20..43 in the render.
    assert mask_to_box(cut.mask) == [3.0, 2.0, 30.0, 24.0]


def test_cut_out_rejects_an_empty_rect():
    rgb, alpha = render_with_car()
    assert cut_out(rgb, [0, 0, 5, 5], CompositeConfig(), alpha) is None
    assert cut_out(rgb, [100, 100, 5, 5], CompositeConfig(), alpha) is None


def test_paste_label_matches_pixels_at_the_border():
    canvas = np.zeros((50, 50, 3), np.uint8)
    cut = Cutout(rgb=np.full((10, 20, 3), 200, np.uint8), mask=np.ones((10, 20), bool))
    mask = paste(canvas, cut, 1.0, 40, -4)  # leaves the right and top borders
    assert mask_to_box(mask) == [40.0, 0.0, 10.0, 6.0]
    assert (canvas[mask] == 200).all() and (canvas[~mask] == 0).all()


def test_compose_boxes_match_the_visible_pasted_pixels_exactly():
    rng = np.random.default_rng(0)
    rgb, alpha = render_with_car()
    cfg = CompositeConfig(mask="alpha", objects=[1, 3], min_visible=0.0, min_pixels=1)
    cut = cut_out(rgb, [15, 20, 30, 24], cfg, alpha)
    for _ in range(20):
        # A uniform background in a colour the object never has: the pixels tell the truth.
        background = np.full((64, 64, 3), (0, 255, 0), np.uint8)
        image, boxes = compose(background, [cut], rng, cfg)
        object_pixels = (image != (0, 255, 0)).any(-1)
        assert boxes == [mask_to_box(object_pixels)]


def test_compose_drops_objects_hidden_by_later_ones():
    class FixedRng:
        def uniform(self, a, b):
            return 1.0

        def integers(self, a, b):
            return 10

    cut = Cutout(rgb=np.full((8, 8, 3), 100, np.uint8), mask=np.ones((8, 8), bool))
    placed = []
    _, boxes = compose(np.zeros((32, 32, 3), np.uint8), [cut, cut], FixedRng(), CompositeConfig(), placed)
    assert boxes == [[10.0, 10.0, 8.0, 8.0]]  # the first copy is completely covered
    assert placed == [(1, 1.0)]               # the box is the second cut-out's, at scale 1


def test_compose_reports_which_cutout_each_box_is_and_its_scale():
    rng = np.random.default_rng(5)
    cfg = CompositeConfig(objects=[1, 2], min_visible=0.0, min_pixels=1, scale=[0.5, 1.5])
    small = Cutout(rgb=np.full((6, 6, 3), 50, np.uint8), mask=np.ones((6, 6), bool))
    wide = Cutout(rgb=np.full((6, 18, 3), 150, np.uint8), mask=np.ones((6, 18), bool))
    for _ in range(10):
        placed = []
        image, boxes = compose(np.zeros((64, 64, 3), np.uint8), [small, wide], rng, cfg, placed)
        assert len(placed) == len(boxes)
        for (index, scale), box in zip(placed, boxes):
            assert index in (0, 1) and 0.5 <= scale <= 1.5
            colour = (50, 150)[index]
            x, y, w, h = (int(v) for v in box)
            assert (image[y:y + h, x:x + w] == colour).any()   # the box holds that cut-out's pixels


def test_background_crop_any_size():
    rng = np.random.default_rng(1)
    for shape in [(30, 200, 3), (480, 640, 3), (64, 64, 3)]:
        assert background_crop(np.zeros(shape, np.uint8), 48, rng, 0.5).shape == (48, 48, 3)


def test_config_validation_names_the_parameter():
    with pytest.raises(InputError, match="check.composite.mask"):
        from_params(CompositeConfig, {"mask": "grabcut"}, "check.composite")
    with pytest.raises(InputError, match="check.composite.close_kernel=4 must be odd"):
        from_params(CompositeConfig, {"close_kernel": 4}, "check.composite")
    with pytest.raises(InputError, match=r"check.composite.scale=\[1.5, 0.5\] has min > max"):
        from_params(CompositeConfig, {"scale": [1.5, 0.5]}, "check.composite")


BLUE, GREEN, MAGENTA = (30, 30, 200), (0, 255, 0), (255, 0, 255)


def _object_cut():
    cut = Cutout(rgb=np.zeros((12, 20, 3), np.uint8), mask=np.ones((12, 20), bool))
    cut.rgb[:] = BLUE
    return cut


@pytest.mark.parametrize("effect, value", [("shadow", 1.0), ("occluder", 1.0), ("distractors", 1.0),
                                           ("border", 0.8)])
def test_each_effect_keeps_labels_on_the_visible_object_pixels(effect, value):
    rng = np.random.default_rng(11)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 1], min_visible=0.0, min_pixels=1, **{effect: value})
    photos = [np.full((40, 40, 3), MAGENTA, np.uint8)]
    seen = 0
    for _ in range(25):
        placed = []
        image, boxes = compose(np.full((64, 64, 3), GREEN, np.uint8), [_object_cut()], rng, cfg, placed, photos)
        object_pixels = (image == BLUE).all(-1)
        if not object_pixels.any():
            assert boxes == []
            continue
        seen += 1
        assert boxes == [mask_to_box(object_pixels)], effect
        assert placed == [(0, placed[0][1])] and cfg.scale[0] <= placed[0][1] <= cfg.scale[1]  # pose unchanged
    assert seen > 10
    if effect == "occluder":  # the occluders did cover part of the object
        assert ((image == MAGENTA).all(-1)).any()


def test_relighting_changes_the_object_not_its_mask_or_label():
    rng = np.random.default_rng(4)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 1], min_visible=0.0, min_pixels=1, light=0.8,
                              colour_cast=0.3, gamma=0.5, exposure=0.4)
    lit = relight(_object_cut(), rng, cfg)
    assert np.array_equal(lit.mask, _object_cut().mask)
    assert not (lit.rgb == BLUE).all() and lit.rgb.std() > 1.0  # a ramp, not one colour
    for _ in range(10):
        image, boxes = compose(np.full((64, 64, 3), GREEN, np.uint8), [_object_cut()], rng, cfg)
        object_pixels = (image != GREEN).any(-1)
        assert boxes == [mask_to_box(object_pixels)]
