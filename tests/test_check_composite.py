"""Composites: the pasted object's label matches its pixels in the composite, to the pixel."""

import dataclasses

import numpy as np
import pytest

from drwlc.check.backgrounds import background_crop, draw_background, load_backgrounds
from drwlc.check.composite import Cutout, compose, cut_out, paste, relight
from drwlc.check.config import CompositeConfig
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


# Domain randomisation: every knob keeps the label on the pixels the object shows.

ALL_ON = dict(procedural=1.0, background_turn=0.5, background_jitter=0.5, feather=0.3, defocus=0.3, motion_blur=0.3,
              blur_px=3.0, noise=0.03, occluder=0.5, occluder_texture=0.5, shapes=0.5, distractors=0.5, light=0.5,
              colour_cast=0.2, gamma=0.3, exposure=0.3, shadow=0.5)


def _nearest_is_object(image, colour=BLUE, others=(GREEN, MAGENTA)):
    """Pixels nearer the object's colour than any other colour in the scene."""
    d = lambda c: np.linalg.norm(image.astype(np.float64) - np.array(c, np.float64), axis=-1)  # noqa: E731
    return d(colour) < np.minimum.reduce([d(c) for c in others])


@pytest.mark.parametrize("effect, value", [("feather", 1.0), ("defocus", 1.0), ("motion_blur", 1.0)])
def test_soft_edges_label_the_pixels_the_object_dominates(effect, value):
    """Feathered, defocused or motion-blurred: the box is the box of the pixels nearer the object's
    colour than the background's (8-bit alpha > 0.5), and the blur did make the edge soft."""
    rng = np.random.default_rng(2)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 1], min_visible=0.0, min_pixels=1, blur_px=4.0,
                              **{effect: value})
    soft = 0
    for _ in range(25):
        visible = []
        image, boxes = compose(np.full((64, 64, 3), GREEN, np.uint8), [_object_cut()], rng, cfg, [], None, visible)
        shown = _nearest_is_object(image, others=(GREEN,))
        assert len(visible) == len(boxes)
        if not boxes:
            assert not shown.any()
            continue
        assert np.array_equal(visible[0], shown), effect
        assert boxes == [mask_to_box(shown)]
        soft += int(((image != BLUE).any(-1) & (image != GREEN).any(-1)).sum() > 0)  # mixed pixels exist
    assert soft > 10


def test_camera_noise_covers_the_image_and_leaves_labels_alone():
    rng = np.random.default_rng(3)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 1], min_visible=0.0, min_pixels=1, noise=0.05)
    for _ in range(10):
        visible = []
        image, boxes = compose(np.full((64, 64, 3), GREEN, np.uint8), [_object_cut()], rng, cfg, [], None, visible)
        if boxes:
            assert boxes == [mask_to_box(visible[0])]
            assert np.array_equal(visible[0], _nearest_is_object(image, others=(GREEN,)))
    assert (image != GREEN).any(-1).mean() > 0.5  # noise everywhere, not only on the object


@pytest.mark.parametrize("effect", ["occluder_texture", "shapes"])
def test_procedural_occluders_and_shapes_keep_labels_exact(effect):
    """Procedural occluders hide part of the object (the label shrinks to what stays visible);
    procedural negatives go under it and are never labelled."""
    rng = np.random.default_rng(6)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 1], min_visible=0.0, min_pixels=1,
                              occluder=1.0 if effect == "occluder_texture" else 0.0, **{effect: 1.0})
    hidden = 0
    for _ in range(25):
        visible, placed = [], []
        image, boxes = compose(np.full((64, 64, 3), GREEN, np.uint8), [_object_cut()], rng, cfg, placed, [], visible)
        object_pixels = (image == BLUE).all(-1)
        if not boxes:
            continue
        assert np.array_equal(visible[0], object_pixels)
        assert boxes == [mask_to_box(object_pixels)]
        scale = placed[0][1]
        x, y, w, h = boxes[0]
        hidden += int(object_pixels.sum() < 0.95 * round(12 * scale) * round(20 * scale)
                      and w * h > object_pixels.sum())
    assert ((image != GREEN).all(-1) & ~object_pixels).any()  # something procedural was drawn
    if effect == "occluder_texture":
        assert hidden > 5  # the occluders did hide part of the object inside its box


def test_every_randomisation_at_once_keeps_the_box_of_the_visible_mask():
    """All knobs on, a real mix of photo and procedural backgrounds: each box is the box of the
    object's visible mask, and the mask lies where the object was pasted."""
    rng = np.random.default_rng(8)
    cfg = dataclasses.replace(CompositeConfig(), objects=[1, 3], min_visible=0.0, min_pixels=1, **ALL_ON)
    photos = [np.full((40, 40, 3), MAGENTA, np.uint8),
              (np.indices((50, 70)).sum(0) % 2 * 255).astype(np.uint8)[..., None].repeat(3, -1)]
    cut = _object_cut()
    labelled = 0
    for _ in range(30):
        visible, placed = [], []
        image, boxes = compose(draw_background(photos, 64, rng, cfg), [cut, cut, cut], rng, cfg, placed, photos,
                               visible)
        assert image.shape == (64, 64, 3) and image.dtype == np.uint8
        assert len(boxes) == len(visible) == len(placed)
        for box, mask in zip(boxes, visible):
            assert mask.any() and box == mask_to_box(mask)
        labelled += len(boxes)
    assert labelled > 20


def test_procedural_backgrounds_turns_and_jitter():
    rng = np.random.default_rng(9)
    photo = np.zeros((80, 100, 3), np.uint8)
    photo[:, :50] = 200
    cfg = dataclasses.replace(CompositeConfig(), procedural=1.0)
    textured = [draw_background([photo], 48, rng, cfg) for _ in range(20)]
    assert all(t.shape == (48, 48, 3) and t.dtype == np.uint8 for t in textured)
    assert len({t.tobytes() for t in textured}) == 20 and np.mean([t.std() for t in textured]) > 5
    plain = dataclasses.replace(CompositeConfig(), background_turn=1.0, background_jitter=1.0)
    shown = [draw_background([photo], 48, rng, plain) for _ in range(20)]
    assert any((s[:24].mean() - s[24:].mean()) ** 2 > 100 for s in shown)  # some halves now lie top / bottom
    assert len({int(s.max()) for s in shown}) > 5                           # brightness jittered


def test_knobs_off_reproduce_the_plain_draws():
    """With every randomisation off, a seed draws the same background and composite as before
    the knobs existed (a crop of a photo, hard edges, no noise)."""
    photo = (np.random.default_rng(0).random((60, 90, 3)) * 255).astype(np.uint8)
    a = draw_background([photo], 32, np.random.default_rng(4), CompositeConfig())
    b = background_crop(photo, 32, _after_index(4), 0.4)
    assert np.array_equal(a, b)


def _after_index(seed):
    rng = np.random.default_rng(seed)
    rng.integers(1)  # draw_background picks one of the photos first
    return rng


def test_textures_config_names_the_parameter():
    with pytest.raises(InputError, match=r"check.composite.textures=\['noise', 'skimage'\] must be"):
        from_params(CompositeConfig, {"textures": ["noise", "skimage"]}, "check.composite")
    with pytest.raises(InputError, match="check.composite.feather"):
        from_params(CompositeConfig, {"feather": 1.5}, "check.composite")


def test_unreadable_or_tiny_background_names_the_file(tmp_path):
    from drwlc.core.io import write_png

    good, tiny, broken = tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.png"
    write_png(good, np.zeros((40, 40, 3), np.uint8))
    write_png(tiny, np.zeros((8, 300, 3), np.uint8))
    broken.write_bytes(b"not a png")
    assert load_backgrounds([good], 32, 16)[0].shape == (40, 40, 3)
    with pytest.raises(InputError, match=r"b.png: background image is 300x8 px, "
                                         r"under check.composite.min_background_px=16"):
        load_backgrounds([good, tiny], 32, 16)
    with pytest.raises(InputError, match=r"c.png: not a readable image"):
        load_backgrounds([good, broken], 32, 16)
