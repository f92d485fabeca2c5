"""Detection at the image's own resolution: the whole image, then tiles at finer scales, merged.

The network sees a small square input (``learn.model.input_size``, 64 px). Letterboxed whole, a
640 x 480 photograph shrinks tenfold and an object a tenth of its width is 6 px at the network:
too few to find. So `detect` runs the network on the whole image and on square tiles of side
T = T_min, 2 T_min, 4 T_min, ... (each resampled to the input), where T_min is the side at which
the smallest object to find (`min_object_px`) still reaches `input_object_px` at the network,
the small end of the sizes training showed it. Tiles overlap by `overlap` of their side, so an
object smaller than half a tile lies whole in one.

Each tile's detections go back to image pixels. A box that touches a tile's side inside the
image was cut by the tile: it is dropped (the object shows whole in another tile or level).
Gamma is the distance at which the model's training camera, its field of view across the longer
side of what the network saw, would see the object this large; a tile of longer side t of an
image of longer side L shows the object L / t times larger than the whole image does (zoomed in, it
looks nearer), so a tile's gamma is multiplied by L / t. The detections of all levels are merged by
non-maximum suppression (IoU `nms_iou`), best score first.

With `redetect`, each kept detection that is small in the image is detected again in a square crop
about its box that frames the object as training renders do (the object `redetect_fill` of the
crop's side, the crop at least `redetect_zoom` times smaller than the image's longer side): its box
and viewpoint come from that crop, at the scale the model knows best; its score stays the first
pass's. An object already framed so by the whole image (a render-sized test image) is left alone:
there the crop is the image again, and a second look only moved boxes at random.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drwlc.core.config import knob
from drwlc.detr.inference import DEFAULT_TOP_K, predict
from drwlc.geometry.boxes import box_iou


@dataclass(frozen=True)
class MultiScaleConfig:
    """How detection covers an image of any size (the `evaluate.detection` section of params.yaml)."""

    tiles: bool = knob(True, help="the tiled levels (false: the whole image only)")
    min_object_px: float = knob(24.0, 2.0, 4096.0, help="the smallest object to find: its box's longer side, px")
    input_object_px: float = knob(12.0, 2.0, 1024.0, help="... and the least it must span at the network input, px")
    overlap: float = knob(0.5, 0.0, 0.9, fixed=True, help="tiles of one level overlap by this share of their side")
    max_tiles: int = knob(256, 1, 100000, fixed=True, help="at most this many tiles an image (coarse levels first)")
    edge_px: float = knob(1.0, 0.0, 64.0, fixed=True,
                                          help="a box this near a tile's inner side was cut by it: dropped, px")
    nms_iou: float = knob(0.5, 0.05, 1.0, fixed=True, help="detections overlapping a better one this much are dropped")
    redetect: bool = knob(True, help="each kept detection detected again in a crop that frames it")
    redetect_fill: float = knob(0.45, 0.05, 1.0, fixed=True, help="the object's share of that crop's side")
    redetect_iou: float = knob(0.3, 0.0, 1.0, fixed=True,
                                              help="the crop's detection must overlap the first box this much")
    redetect_zoom: float = knob(2.0, 1.0, 100.0,
                                fixed=True, help="... and only where that crop magnifies the object at least this much")
    batch_size: int = knob(64, 1, 4096, help="windows a forward pass")


@dataclass(frozen=True)
class Window:
    """What one network input shows: a crop of the image resized by `scale` (crop pixels a pixel
    of the image), its top-left corner at (x0, y0) in image pixels, cw x ch crop pixels; `inner`
    marks its sides that lie inside the image (left, top, right, bottom), where a box touching
    them was cut."""

    x0: float
    y0: float
    cw: int
    ch: int
    scale: float = 1.0
    inner: tuple[bool, bool, bool, bool] = (False, False, False, False)

    @property
    def longer(self) -> float:
        """The longer side of what the crop shows, in image pixels."""
        return max(self.cw, self.ch) / self.scale


def positions(length: int, side: int, overlap: float) -> list[int]:
    """Starts of windows of `side` covering [0, length), evenly spaced, at most (1 - overlap) side apart."""
    if side >= length:
        return [0]
    n = math.ceil((length - side) / max(1.0, side * (1.0 - overlap))) + 1
    return sorted({int(round(k * (length - side) / (n - 1))) for k in range(n)})


def tile_sides(width: int, height: int, input_size: int, cfg: MultiScaleConfig) -> list[float]:
    """The tile sides of an image in its pixels, finest first: T_min = min_object_px x input /
    input_object_px, doubling while a tile is smaller than the image's longer side."""
    longer = max(width, height)
    side = cfg.min_object_px * input_size / cfg.input_object_px
    sides = []
    while side < longer:
        sides.append(side)
        side *= 2.0
    return sides


def tiles(image: np.ndarray, input_size: int, cfg: MultiScaleConfig) -> tuple[list[np.ndarray], list[Window]]:
    """The tiles of every level, coarse to fine, at most `max_tiles`: each level is the image resized
    once (a tile of side T becomes the network's input side), cut into input-sized crops."""
    from drwlc.detr.augment import warp

    h, w = image.shape[:2]
    crops, wins = [], []
    for side in reversed(tile_sides(w, h, input_size, cfg)):
        s = input_size / side
        wr, hr = max(1, round(w * s)), max(1, round(h * s))
        xs, ys = positions(wr, input_size, cfg.overlap), positions(hr, input_size, cfg.overlap)
        if len(wins) + len(xs) * len(ys) > cfg.max_tiles:
            break
        small = warp(image.astype(np.float32) / 255.0, (hr, wr), (wr / w, hr / h), (0.0, 0.0))
        small = np.clip(np.round(small * 255.0), 0, 255).astype(np.uint8)
        for yr in ys:
            for xr in xs:
                crop = np.ascontiguousarray(small[yr:yr + input_size, xr:xr + input_size])
                ch, cw = crop.shape[:2]
                crops.append(crop)
                wins.append(Window(xr / s, yr / s, cw, ch, s, (xr > 0, yr > 0, xr + cw < wr, yr + ch < hr)))
    return crops, wins


def _cut_by(box, window: Window, edge: float) -> bool:
    """Whether a box [x, y, w, h] (crop pixels) touches a side of the window inside the image."""
    x, y, w, h = box
    left, top, right, bottom = window.inner
    return (left and x <= edge) or (top and y <= edge) or (right and x + w >= window.cw - edge) or \
        (bottom and y + h >= window.ch - edge)


def _in_image(det: dict, window: Window, longer: int) -> dict:
    """A window's detection in image pixels, gamma relative to the image's longer side (module
    docstring)."""
    x, y, w, h = det["bbox"]
    s, k = window.scale, longer / window.longer
    return {**det, "bbox": [x / s + window.x0, y / s + window.y0, w / s, h / s], "gamma": det["gamma"] * k}


def suppress(dets: list[dict], iou: float) -> list[dict]:
    """Non-maximum suppression: best score first, a detection overlapping a kept one by more than
    `iou` dropped."""
    order = sorted(dets, key=lambda d: -d["score"])
    if not order:
        return []
    boxes = np.asarray([d["bbox"] for d in order], dtype=np.float64)
    overlap = box_iou(boxes[:, None], boxes[None])  # (n, n), computed once
    alive = np.ones(len(order), bool)
    kept = []
    for i in range(len(order)):
        if alive[i]:
            kept.append(order[i])
            alive &= overlap[i] <= iou
    return kept


def crop_window(box, width: int, height: int, fill: float) -> Window:
    """The square about a box's centre whose side is its longer side / `fill`, clipped to the image."""
    x, y, w, h = box
    side = max(w, h, 1.0) / fill
    cx, cy = x + w / 2.0, y + h / 2.0
    x0, y0 = max(0, int(math.floor(cx - side / 2))), max(0, int(math.floor(cy - side / 2)))
    x1, y1 = min(width, int(math.ceil(cx + side / 2))), min(height, int(math.ceil(cy + side / 2)))
    return Window(x0, y0, max(x1 - x0, 1), max(y1 - y0, 1))


def _crop(image: np.ndarray, win: Window) -> np.ndarray:
    x0, y0 = int(win.x0), int(win.y0)
    return np.ascontiguousarray(image[y0:y0 + win.ch, x0:x0 + win.cw])


def redetect(model, image: np.ndarray, dets: list[dict], cfg: MultiScaleConfig) -> list[dict]:
    """Each detection's box and viewpoint from a crop that frames it (module docstring); a crop
    that finds nothing overlapping the box leaves the detection as it was."""
    h, w = image.shape[:2]
    wins = [crop_window(d["bbox"], w, h, cfg.redetect_fill) for d in dets]
    zoomed = [win.longer * cfg.redetect_zoom <= max(w, h) for win in wins]
    todo = [k for k, z in enumerate(zoomed) if z]
    if not todo:
        return dets
    found = predict(model, [_crop(image, wins[k]) for k in todo], score_threshold=0.0, top_k=None,
                    batch_size=cfg.batch_size)
    by_crop: dict[int, list[dict]] = {}
    for r in found:
        by_crop.setdefault(todo[int(r["image_id"]) - 1], []).append(r)
    out = []
    for k, (det, win) in enumerate(zip(dets, wins)):
        if not zoomed[k]:
            out.append(det)
            continue
        candidates = [_in_image(r, win, max(w, h)) for r in by_crop.get(k, [])]
        candidates = [c for c in candidates if float(box_iou(c["bbox"], det["bbox"])) >= cfg.redetect_iou]
        if not candidates:
            out.append(det)
            continue
        best = max(candidates, key=lambda c: c["score"] * float(box_iou(c["bbox"], det["bbox"])))
        out.append({**best, "score": det["score"], "image_id": det["image_id"]})
    return out


def detect(model, image: np.ndarray, cfg: MultiScaleConfig, score_threshold: float = 0.05,
           top_k: int | None = DEFAULT_TOP_K, image_id: int = 1) -> list[dict]:
    """COCO results of one RGB uint8 image (H, W, 3) at its own resolution (module docstring), best first."""
    h, w = image.shape[:2]
    crops, wins = [image], [Window(0.0, 0.0, w, h)]
    if cfg.tiles:
        more = tiles(image, int(model.config["input_size"]), cfg)
        crops, wins = crops + more[0], wins + more[1]
    raw = predict(model, crops, score_threshold=score_threshold, top_k=None, batch_size=cfg.batch_size)
    dets = []
    for r in raw:
        win = wins[int(r["image_id"]) - 1]
        if _cut_by(r["bbox"], win, cfg.edge_px):
            continue
        dets.append({**_in_image(r, win, max(w, h)), "image_id": int(image_id)})
    dets = suppress(dets, cfg.nms_iou)[:top_k]
    if cfg.redetect and dets:
        dets = redetect(model, image, dets, cfg)
    return dets


def detect_images(model, images, cfg: MultiScaleConfig, score_threshold: float = 0.05,
                  top_k: int | None = DEFAULT_TOP_K, image_ids=None) -> list[dict]:
    """`detect` over a list of images (ids 1..N by default), their results in order."""
    image_ids = list(range(1, len(images) + 1)) if image_ids is None else list(image_ids)
    out = []
    for image, image_id in zip(images, image_ids):
        out += detect(model, np.asarray(image), cfg, score_threshold, top_k, image_id)
    return out
