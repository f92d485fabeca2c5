"""Checking's composites: the pasted object's label matches its pixels in the composite, to the pixel."""

import dataclasses

import numpy as np
import pytest

from drwlc.check.composite import compose, cut_out, draw_background
from drwlc.check.config import CompositeConfig
from drwlc.composite.backgrounds import background_crop
from drwlc.composite.paste import Cutout
from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.geometry.boxes import mask_to_box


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
            return 0.0  # sizes are log-uniform: exp(0), scale 1

        def integers(self, a, b):
            return 10

        def random(self):
            return 1.0  # no chance taken: no empty composite, no other aspect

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


def test_objects_far_over_the_border_keep_labels_on_their_visible_pixels():
    rng = np.random.default_rng(11)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 1], min_visible=0.0, min_pixels=1, border=0.8)
    seen = 0
    for _ in range(25):
        placed = []
        image, boxes = compose(np.full((64, 64, 3), GREEN, np.uint8), [_object_cut()], rng, cfg, placed)
        object_pixels = (image == BLUE).all(-1)
        if not object_pixels.any():
            assert boxes == []
            continue
        seen += 1
        assert boxes == [mask_to_box(object_pixels)]
        assert placed == [(0, placed[0][1])] and cfg.scale[0] <= placed[0][1] <= cfg.scale[1]  # pose unchanged
    assert seen > 10


def test_each_box_is_the_box_of_the_visible_mask():
    """Up to three objects over each other in crops of a plain and a checkered photo: each box is
    the box of the object's visible mask."""
    rng = np.random.default_rng(8)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 3], min_visible=0.0, min_pixels=1)
    photos = [np.full((40, 40, 3), MAGENTA, np.uint8),
              (np.indices((50, 70)).sum(0) % 2 * 255).astype(np.uint8)[..., None].repeat(3, -1)]
    cut = _object_cut()
    labelled = 0
    for _ in range(30):
        visible, placed = [], []
        image, boxes = compose(draw_background(photos, 64, rng, cfg.background_scale_min), [cut, cut, cut], rng, cfg,
                               placed, visible)
        assert image.shape == (64, 64, 3) and image.dtype == np.uint8
        assert len(boxes) == len(visible) == len(placed)
        for box, mask in zip(boxes, visible):
            assert mask.any() and box == mask_to_box(mask)
        if visible:  # together the visible masks are the object's pixels in the composite
            assert np.array_equal(np.logical_or.reduce(visible), (image == BLUE).all(-1))
        labelled += len(boxes)
    assert labelled > 20


def test_a_background_is_a_crop_of_a_random_photo():
    photo = (np.random.default_rng(0).random((60, 90, 3)) * 255).astype(np.uint8)
    a = draw_background([photo], 32, np.random.default_rng(4), 0.4)
    b = background_crop(photo, 32, _after_index(4), 0.4)
    assert np.array_equal(a, b)


def _after_index(seed):
    rng = np.random.default_rng(seed)
    rng.integers(1)  # draw_background picks one of the photos first
    return rng
