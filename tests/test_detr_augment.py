"""The augmentation keeps labels consistent with the picture; the datasets read label_boxes output."""

import numpy as np
import pytest
import torch
from detr_toys import plain_augment

from drwlc.core.config import from_params
from drwlc.core.errors import InputError
from drwlc.core.io import write_png
from drwlc.detr.augment import AugmentConfig, augment, transform_boxes
from drwlc.detr.data import ImageDataset, RenderDataset, letterbox
from drwlc.detr.synthetic import write_synthetic_renders
from drwlc.formats.coco import CocoBuilder
from drwlc.geometry.boxes import mask_to_box
from drwlc.sim.effects import CameraEffects

RED = np.array([0.9, 0.1, 0.1], np.float32)


def _render(h=64, w=64, box=(12, 20, 30, 14)):
    """A red rectangle on white with an exact alpha map; box [x, y, w, h] in pixels."""
    x, y, bw, bh = box
    alpha = np.zeros((h, w), np.float32)
    alpha[y:y + bh, x:x + bw] = 1.0
    rgb = np.ones((h, w, 3), np.float32)
    rgb[alpha > 0] = RED
    return rgb, alpha, np.array([box], np.float64)


@pytest.mark.parametrize("seed", range(12))
def test_box_is_tight_box_of_augmented_alpha(seed):
    rgb, alpha, boxes = _render()
    poses = np.array([[30.0, 20.0, 1.3]])
    cfg = plain_augment(scale=[0.6, 1.7], shift=0.2, min_visible=0.0)
    out, a, b, p, keep = augment(rgb, alpha, boxes, poses, np.random.default_rng(seed), cfg)
    assert out.shape == rgb.shape and a.shape == alpha.shape
    tight = mask_to_box(a > 0.5)
    assert keep.tolist() == [0] and tight is not None
    assert np.abs(np.asarray(tight) - b[0]).max() <= 1.0, (tight, b[0])
    s = b[0, 2] / boxes[0, 2] if b[0, 0] > 0 and b[0, 0] + b[0, 2] < 64 else None
    if s is not None:  # the box was not clipped: its width gives the zoom, gamma follows 1 / s
        assert p[0, 2] == pytest.approx(1.3 / s, rel=1e-9)
    assert p[0, :2].tolist() == [30.0, 20.0]


def test_gamma_scales_inverse_to_zoom():
    rgb, alpha, boxes = _render(box=(20, 24, 16, 10))
    poses = np.array([[0.0, 0.0, 1.2]])
    cfg = plain_augment(scale=[2.0, 2.0], shift=0.0, background=False)
    out, a, b, p, _ = augment(rgb, alpha, boxes, poses, np.random.default_rng(0), cfg)
    assert p[0, 2] == pytest.approx(0.6)
    # Zoom is about the box centre (28, 29), which stays put.
    assert b[0].tolist() == pytest.approx([12.0, 19.0, 32.0, 20.0])
    assert mask_to_box(a > 0.5) == [12.0, 19.0, 32.0, 20.0]
    # Zooming out by 2 instead: half the size, twice the distance.
    cfg = plain_augment(scale=[0.5, 0.5], shift=0.0, background=False)
    _, a, b, p, _ = augment(rgb, alpha, boxes, poses, np.random.default_rng(0), cfg)
    assert p[0, 2] == pytest.approx(2.4)
    assert b[0].tolist() == pytest.approx([24.0, 26.5, 8.0, 5.0])
    assert np.abs(np.asarray(mask_to_box(a > 0.5)) - b[0]).max() <= 1.0


def test_background_replaced_through_alpha():
    rgb, alpha, boxes = _render()
    alpha = alpha.copy()
    alpha[20:34, 12] = 0.5  # a half-transparent edge column
    rgb[20:34, 12] = 0.5 * RED + 0.5 * 1.0  # composited on white, as renders are
    cfg = plain_augment(scale=[1.0, 1.0], shift=0.0, white_prob=0.0)
    out, a, *_ = augment(rgb, alpha, boxes, np.zeros((1, 3)) + 1, np.random.default_rng(3), cfg)
    bg = out[0, 0]
    assert not np.allclose(bg, 1.0)                        # a new background colour
    assert np.allclose(out[a == 0], bg, atol=1e-5)         # everywhere outside the object
    assert np.allclose(out[25, 20], RED, atol=1e-5)        # the object keeps its colour
    assert np.allclose(out[25, 12], 0.5 * RED + 0.5 * bg, atol=1e-5)  # edges mix by alpha


def test_boxes_clip_and_drop():
    boxes = np.array([[-10.0, 10.0, 20.0, 10.0],   # half outside: clipped, kept at min_visible 0.5
                      [-18.0, 30.0, 20.0, 10.0],   # 10% inside: dropped
                      [10.0, 10.0, 10.0, 10.0]])
    out, keep = transform_boxes(boxes, 1.0, (0.0, 0.0), 64, 64, min_visible=0.5)
    assert keep.tolist() == [0, 2]
    assert out.tolist() == [[0.0, 10.0, 10.0, 10.0], [10.0, 10.0, 10.0, 10.0]]
    rgb, alpha, b = _render(box=(50, 20, 12, 12))
    cfg = plain_augment(scale=[1.0, 1.0], shift=0.0)
    _, _, nb, np_, keep = augment(rgb, alpha, b, np.ones((1, 3)), np.random.default_rng(0), cfg)
    assert keep.tolist() == [0] and nb.shape == (1, 4) and np_.shape == (1, 3)


def test_augment_is_seeded():
    rgb, alpha, boxes = _render()
    cfg = plain_augment()
    a = augment(rgb, alpha, boxes, np.ones((1, 3)), np.random.default_rng(7), cfg)
    b = augment(rgb, alpha, boxes, np.ones((1, 3)), np.random.default_rng(7), cfg)
    c = augment(rgb, alpha, boxes, np.ones((1, 3)), np.random.default_rng(8), cfg)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[2], b[2])
    assert not np.array_equal(a[0], c[0])


def test_camera_effects_change_pixels_not_labels():
    rgb, alpha, boxes = _render()
    poses = np.array([[30.0, 20.0, 1.3]])
    plain = plain_augment(white_prob=1.0)
    noisy = plain_augment(white_prob=1.0, effects=CameraEffects(0.1, 0.0, 0.05, 0.0))
    a = augment(rgb, alpha, boxes, poses, np.random.default_rng(4), plain)
    b = augment(rgb, alpha, boxes, poses, np.random.default_rng(4), noisy)
    # Same geometry and labels (effects draw after the warp); different, noisier pixels.
    assert np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3]) and np.array_equal(a[1], b[1])
    diff = b[0] - a[0]
    assert 0.02 < diff.std() < 0.1 and b[0].min() >= 0.0 and b[0].max() <= 1.0


def test_augment_config_rejects_bad_values():
    def config(section):
        return from_params(AugmentConfig, section, "learn.augment")

    with pytest.raises(InputError, match="learn.augment.scale"):
        config({"scale": [1.5, 0.5]})
    with pytest.raises(InputError, match="learn.augment.shfit"):
        config({"shfit": 0.1})
    with pytest.raises(InputError, match="learn.augment.effects.noise"):
        config({"effects": {"noise": 0.1}})
    with pytest.raises(InputError, match="learn.augment.effects.noise_std"):
        config({"effects": {"noise_std": 2.0}})
    # A section that sets only some effects keeps learn's defaults for the others.
    assert config({"effects": {"noise_std": 0.0}}).effects.blur_sigma == AugmentConfig().effects.blur_sigma


def test_render_dataset_targets_match_image(tmp_path):
    labels = write_synthetic_renders(tmp_path, 6, size=64, seed=1)
    ds = RenderDataset(labels, tmp_path, 32, plain_augment(scale=[0.8, 1.25], shift=0.1, min_visible=0.0), seed=0)
    assert len(ds) == 6 and ds.category_ids == [1]
    for key in [(0, 0), (0, 1), (5, 3)]:
        image, target = ds[key]
        assert image.shape == (3, 32, 32) and image.dtype == torch.float32
        assert 0.0 <= image.min() and image.max() <= 1.0
        assert target["labels"].tolist() == [0]
        cx, cy, w, h = (target["boxes"][0] * 32).tolist()
        # The object is where the box says: its pixels differ from the (uniform) background.
        bg = image[:, 0, 0]
        inside = image[:, int(cy), int(cx)]
        assert (inside - bg).abs().max() > 0.05
        assert target["pose"].shape == (1, 3)
    a, _ = ds[(2, 0)]
    b, _ = ds[(2, 0)]
    c, _ = ds[(2, 1)]
    assert torch.equal(a, b) and not torch.equal(a, c)  # a function of (seed, epoch, index)


def test_image_dataset_letterboxes_and_maps_boxes(tmp_path):
    img = np.full((40, 80, 3), 255, np.uint8)
    img[10:20, 40:60] = (0, 0, 200)
    write_png(tmp_path / "images" / "a.png", img)
    coco = CocoBuilder()
    iid = coco.add_image("images/a.png", 80, 40)
    coco.add_annotation(iid, [40, 10, 20, 10], 1.0, 2.0, 3.0)
    ds = ImageDataset(coco.to_dict(), tmp_path, 32)
    image, target = ds[0]
    r, px, py = target["transform"]
    assert (r, px, py) == (0.4, 0.0, 8.0)
    assert (target["boxes"][0] * 32).tolist() == pytest.approx([20.0, 14.0, 8.0, 4.0])
    assert torch.allclose(image[:, 0, 0], torch.ones(3))  # white padding
    assert image[2, 14, 20] > 0.6 and image[0, 14, 20] < 0.1


def test_letterbox_identity_for_same_size():
    img = (np.random.default_rng(0).uniform(size=(32, 32, 3)) * 255).astype(np.uint8)
    out, t = letterbox(img, 32)
    assert t == (1.0, 0.0, 0.0)
    assert np.allclose(out, img / 255.0, atol=1e-6)


def test_dataset_errors_name_the_problem(tmp_path):
    labels = write_synthetic_renders(tmp_path, 2, size=32)
    coco = __import__("json").loads(labels.read_text())
    del coco["images"][1]["alpha_file"]
    with pytest.raises(InputError, match="has no alpha_file"):
        RenderDataset(coco, tmp_path, 32)
    coco = __import__("json").loads(labels.read_text())
    coco["annotations"][0]["gamma"] = 0.0
    with pytest.raises(InputError, match="gamma"):
        RenderDataset(coco, tmp_path, 32)
    (tmp_path / "alpha" / "000001.png").unlink()
    ds = RenderDataset(labels, tmp_path, 32)
    with pytest.raises(InputError, match="000001.png: alpha map not found"):
        ds[1]
