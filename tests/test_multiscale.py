"""Detection at the image's own resolution (drwlc.detr.multiscale), with an oracle network that
finds a red square only when it spans enough pixels of its input: the windows, the merge, gamma
across levels, the crop re-detection."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drwlc.detr.multiscale import MultiScaleConfig, crop_window, detect, positions, suppress, tile_sides, tiles

INPUT = 64
K = 100.0  # the oracle's gamma: K / (the square's side at the network input, px)


class OracleModel:
    """Finds the red pixels of its input when they span at least `least` px: one query at their
    box with score 0.9 and gamma = K / their side at the input; a second query, empty, 0.01."""

    training = False
    config = {"input_size": INPUT}
    num_classes = 1
    category_ids = [1]

    def __init__(self, least: float = 8.0):
        self.least = least
        self.calls = 0

    def eval(self):
        return self

    def train(self, mode=True):
        return self

    def parameters(self):
        return iter([torch.empty(0)])

    def __call__(self, x: torch.Tensor) -> dict:
        self.calls += x.shape[0]
        b = x.shape[0]
        logits, boxes, pose = torch.zeros((b, 2, 2)), torch.full((b, 2, 4), 0.5), torch.zeros((b, 2, 4))
        logits[..., 0] = -5.0  # nothing: "no object" (the last class) wins
        boxes[:, :, 2:] = 0.1
        for i in range(b):
            red = (x[i, 0] > 0.8) & (x[i, 1] < 0.3) & (x[i, 2] < 0.3)
            ys, xs = torch.nonzero(red, as_tuple=True)
            if len(xs) == 0:
                continue
            x0, x1, y0, y1 = xs.min().item(), xs.max().item() + 1, ys.min().item(), ys.max().item() + 1
            side = max(x1 - x0, y1 - y0)
            if side < self.least:
                continue
            logits[i, 0] = torch.tensor([2.2, 0.0])  # softmax: 0.9 object
            boxes[i, 0] = torch.tensor([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0]) / INPUT
            pose[i, 0] = torch.tensor([30.0, 20.0, K / side, 0.0])
        logits[:, 1] = torch.tensor([-4.6, 0.0])  # 0.01
        return {"pred_logits": logits, "pred_boxes": boxes, "pred_pose": pose}

    def decode_pose(self, raw):
        return raw[..., :3]


def picture(width=640, height=480, box=(400, 300, 20, 20)) -> np.ndarray:
    rng = np.random.default_rng(0)
    image = rng.integers(60, 200, (height, width, 3), dtype=np.uint8)
    image[..., 0] = np.minimum(image[..., 0], 150)  # nothing else is red
    x, y, w, h = box
    image[y:y + h, x:x + w] = (255, 0, 0)
    return image


def test_tiles_cover_the_image_at_every_level_and_mark_their_inner_sides():
    cfg = MultiScaleConfig()
    assert tile_sides(640, 480, INPUT, cfg) == [128, 256, 512]  # 24 px x 64 / 12 px, doubling
    assert tile_sides(128, 128, INPUT, cfg) == []                # the test sets' images: the whole image only
    starts = positions(640, 128, 0.5)
    assert starts[0] == 0 and starts[-1] == 512 and max(np.diff(starts)) <= 64
    crops, wins = tiles(picture(), INPUT, cfg)
    assert len(crops) == len(wins) == 2 + 12 + 63 and all(c.shape[0] <= INPUT and c.shape[1] <= INPUT for c in crops)
    for side in (128.0, 256.0):
        level = [w for w in wins if w.scale == INPUT / side]
        covered = np.zeros((480, 640), bool)
        for w in level:
            x0, y0 = int(round(w.x0)), int(round(w.y0))
            covered[y0:y0 + int(round(w.ch / w.scale)), x0:x0 + int(round(w.cw / w.scale))] = True
            assert w.inner[:2] == (w.x0 > 0, w.y0 > 0)
        assert covered.all()
    capped = tiles(picture(), INPUT, MultiScaleConfig(max_tiles=20))[1]
    assert len(capped) <= 20 and {round(w.longer) for w in capped} == {512, 256}  # the finest level goes first


def test_a_small_object_is_found_by_the_tiles_not_by_the_whole_image():
    image = picture()
    model = OracleModel()
    whole = detect(model, image, MultiScaleConfig(tiles=False, redetect=False), 0.5)
    assert whole == []  # 20 px of 640: 2 px at the network
    found = detect(model, image, MultiScaleConfig(redetect=False), 0.5)
    assert len(found) == 1 and np.allclose(found[0]["bbox"], [400, 300, 20, 20], atol=2.5)
    # gamma in the whole image's terms: K over the side the whole image would have shown (20 x 64 / 640)
    assert found[0]["gamma"] == pytest.approx(K / (20 * INPUT / 640), rel=0.15)


def test_a_box_cut_by_a_tile_side_is_dropped_and_duplicates_are_merged():
    image = picture(box=(250, 200, 30, 30))
    found = detect(OracleModel(), image, MultiScaleConfig(redetect=False), 0.5, top_k=None)
    assert len(found) == 1 and np.allclose(found[0]["bbox"], [250, 200, 30, 30], atol=2.5)
    dets = [{"bbox": [0, 0, 10, 10], "score": 0.5}, {"bbox": [1, 0, 10, 10], "score": 0.9},
            {"bbox": [50, 50, 10, 10], "score": 0.2}]
    assert [d["score"] for d in suppress(dets, 0.5)] == [0.9, 0.2]


def test_the_crop_redetection_frames_the_object_and_keeps_the_first_score():
    image = picture(box=(100, 100, 40, 40))
    win = crop_window([100, 100, 40, 40], 640, 480, 0.45)
    assert win.longer == pytest.approx(40 / 0.45, abs=2) and win.x0 + win.cw / 2 == pytest.approx(120, abs=1)
    model = OracleModel(least=15)  # the whole image (40 px -> 4 px) and the coarse tiles miss it
    first = detect(model, image, MultiScaleConfig(redetect=False), 0.5)
    again = detect(model, image, MultiScaleConfig(redetect=True), 0.5)
    assert len(first) == len(again) == 1 and again[0]["score"] == first[0]["score"]
    assert np.allclose(again[0]["bbox"], [100, 100, 40, 40], atol=1.5)
    assert again[0]["gamma"] == pytest.approx(first[0]["gamma"], rel=0.1)  # the same distance from either window
    # An object the whole image already frames (a render-sized image): no second look.
    small = picture(128, 128, box=(40, 40, 50, 50))
    calls = model.calls
    plain = detect(model, small, MultiScaleConfig(redetect=False), 0.5)
    assert detect(model, small, MultiScaleConfig(redetect=True), 0.5) == plain and model.calls == calls + 2


def test_a_640x480_image_takes_a_bounded_number_of_network_inputs():
    model = OracleModel()
    detect(model, picture(), MultiScaleConfig(), 0.5)
    assert model.calls == 1 + 2 + 12 + 63 + 1  # whole, 512, 256, 128 px tiles and one re-detection
