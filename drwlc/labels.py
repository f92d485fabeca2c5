"""Labelling the watch set: the paper's morphological boxes (Eqs. 3 and 4), and their audit.

Polarity. The renders are a dark-ish object on a white backdrop, so throughout this
module *foreground is darker than a threshold level*: a pixel is object when its gray
value is strictly below the level. A threshold T is a backdrop level, given either

* ``ratio`` mode: a share of the image's own maximum, level = T x max(img), T in (0, 1];
* ``absolute`` mode: a gray level on the 0..255 scale, level = T, T in (0, 255].

Eq. 3, the occupied region (one box for the whole set): the mean of all N RGB renders,
to gray, Gaussian filter, binary threshold T_occ, bounding rectangle. The paper writes
T_occ = 0.95 x max(Gauss_img). On a white backdrop max(Gauss_img) is the backdrop
(pixels that no view covers stay at 255), so the region is the pixels *darker than 95%
of the backdrop*. A pixel covered by an object of gray g in a fraction f of the views is
darkened by f (255 - g) in the mean, so it is in the region once f (255 - g) > 0.05 x 255:
the region is where the object sits in a sizeable share of views (f > 10% for a mid-gray
object), not the union of every footprint. Keeping the pixels *above* 0.95 x max, as a
literal reading of a binary threshold would on this backdrop, selects the backdrop: the
box would be the whole image and the ratio test of Eq. 4 would pass anything.

Eq. 4, per image: gray, morphological close with the current kernel, binary threshold
T_single (level from the gray image before the close: T_single x max(Gray_img), as the
paper writes it), bounding rectangle temp_region, and

    ratio = area(temp_region ∩ Occ_region) / area(temp_region),

accepted when ratio > T_rect; otherwise the kernel grows by `close_kernel_step` and the
image is tried again, up to `close_kernel_max`. The close (dilate = max filter, then
erode = min filter) on the gray image is the operation that removes *dark* features
that the kernel does not fit into: specks and speck clusters of floater noise narrower
than the kernel vanish, while the object (wider than the kernel) is restored to its
shape by the erosion. It is the same as an open of the inverted image. Thin dark parts
of the object narrower than the kernel (an antenna) are removed too, which is why the
kernel starts small and grows only when the ratio test fails.

Rejection, never a silent box: an image with no pixel below the T_single level is
rejected as "no foreground"; one whose foreground the close removes entirely, or whose
ratio never exceeds T_rect up to the largest kernel, is rejected with the reason. A box
is always the bounding rectangle of at least one pixel inside the image. Rejected images
are left out of the COCO file altogether (an image without an annotation would teach the
detector that the object is absent); they are listed in the rejected list instead.
"""

from __future__ import annotations

import io
import math
import os
from collections import Counter
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Iterable, Sequence

import cv2
import numpy as np
from tqdm import tqdm

from drwlc.boxes import box_iou, intersection_area, mask_to_box
from drwlc.coco import CocoBuilder
from drwlc.config import knob
from drwlc.errors import InputError
from drwlc.io import atomic_write_bytes, read_rgb
from drwlc.watch import WatchSet, read_watch

MODES = ("ratio", "absolute")
KERNEL_SHAPES = {"rect": cv2.MORPH_RECT, "ellipse": cv2.MORPH_ELLIPSE, "cross": cv2.MORPH_CROSS}
DEFAULT_WHERE = "params.yaml: label_boxes"
IOU_GOOD = 0.75


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


@dataclass(frozen=True)
class LabelConfig:
    """The thresholds and kernels of Eqs. 3 and 4 (the paper's defaults)."""

    T_occ: float = knob(0.95)
    T_occ_mode: str = knob("ratio", choices=MODES)   # ratio: T x max gray; absolute: T in [0, 255]
    T_single: float = knob(0.9)
    T_single_mode: str = knob("ratio", choices=MODES)
    T_rect: float = knob(0.75)
    blur_kernel: int = knob(5)           # Gaussian filter of Eq. 3: odd size in pixels (1 = no blur)
    blur_sigma: float = knob(0.0)        # 0: OpenCV's sigma for the size, 0.3 ((k - 1) / 2 - 1) + 0.8
    close_kernel: int = knob(3)          # first close kernel of Eq. 4 (odd, pixels; 1 = no close)
    close_kernel_step: int = knob(2)     # growth per retry (even, so kernels stay odd)
    close_kernel_max: int = knob(15)     # largest kernel tried before the image is rejected
    close_kernel_shape: str = knob("rect", choices=tuple(KERNEL_SHAPES))

    def validate(self, where=DEFAULT_WHERE) -> None:
        where = str(where)
        for name in ("T_occ", "T_single"):
            value, mode = getattr(self, name), getattr(self, f"{name}_mode")
            if mode not in MODES:
                raise InputError(f"{where}.{name}_mode={mode!r} must be one of {', '.join(MODES)}")
            hi = 1.0 if mode == "ratio" else 255.0
            if not _is_number(value) or not 0 < value <= hi:
                unit = "a share of the image maximum" if mode == "ratio" else "a gray level"
                raise InputError(f"{where}.{name}={value!r} must be in (0, {hi:g}] ({unit}, "
                                 f"{name}_mode={mode})")
        if not _is_number(self.T_rect) or not 0 < self.T_rect < 1:
            raise InputError(f"{where}.T_rect={self.T_rect!r} must be in (0, 1)")
        for name in ("blur_kernel", "close_kernel", "close_kernel_max"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1 or v % 2 == 0:
                raise InputError(f"{where}.{name}={v!r} must be an odd positive integer (pixels)")
        if self.close_kernel_max < self.close_kernel:
            raise InputError(f"{where}.close_kernel_max={self.close_kernel_max} must be >= "
                             f"close_kernel={self.close_kernel}")
        s = self.close_kernel_step
        if not _is_int(s) or s < 2 or s % 2:
            raise InputError(f"{where}.close_kernel_step={s!r} must be a positive even integer")
        if not _is_number(self.blur_sigma) or self.blur_sigma < 0:
            raise InputError(f"{where}.blur_sigma={self.blur_sigma!r} must be >= 0 (0: from blur_kernel)")
        if self.close_kernel_shape not in KERNEL_SHAPES:
            raise InputError(f"{where}.close_kernel_shape={self.close_kernel_shape!r} must be one of "
                             f"{', '.join(KERNEL_SHAPES)}")

    def kernels(self) -> list[int]:
        return list(range(self.close_kernel, self.close_kernel_max + 1, self.close_kernel_step))


def threshold_level(img: np.ndarray, value: float, mode: str) -> float:
    """The backdrop level of a threshold: value x max(img) (ratio) or value (absolute)."""
    return float(value) * float(img.max()) if mode == "ratio" else float(value)


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """RGB (uint8 or float on the 0..255 scale) to gray with OpenCV's weights."""
    if rgb.dtype not in (np.uint8, np.float32):
        rgb = rgb.astype(np.float32)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


@dataclass
class OccupiedRegion:
    """Eq. 3's result: the box (None if the mean image has no foreground) and its inputs."""

    box: list[float] | None
    gauss: np.ndarray  # the blurred gray mean image (H, W) float32, 0..255
    level: float


def occupied_region(mean_rgb: np.ndarray, cfg: LabelConfig) -> OccupiedRegion:
    """Eq. 3 on the mean of the renders (H, W, 3) on the 0..255 scale."""
    gray = to_gray(np.asarray(mean_rgb, dtype=np.float32))
    k = cfg.blur_kernel
    gauss = cv2.GaussianBlur(gray, (k, k), cfg.blur_sigma) if k > 1 else gray
    level = threshold_level(gauss, cfg.T_occ, cfg.T_occ_mode)
    return OccupiedRegion(box=mask_to_box(gauss < level), gauss=gauss, level=level)


@dataclass
class ImageLabel:
    """Eq. 4's result for one image."""

    accepted: bool
    box: list[float] | None = None
    kernel: int | None = None  # the close kernel that gave the accepted box
    ratio: float | None = None  # area(box ∩ Occ) / area(box) of the accepted box
    attempts: list[tuple[int, float]] = field(default_factory=list)  # (kernel, ratio) tried
    reason: str = ""


def close_kernel(size: int, shape: str = "rect") -> np.ndarray:
    return cv2.getStructuringElement(KERNEL_SHAPES[shape], (size, size))


def label_image(rgb: np.ndarray, occ_box, cfg: LabelConfig) -> ImageLabel:
    """Eq. 4 for one RGB uint8 render against the occupied region `occ_box` [x, y, w, h]."""
    gray = to_gray(np.asarray(rgb))
    level = threshold_level(gray, cfg.T_single, cfg.T_single_mode)
    if not np.any(gray < level):
        return ImageLabel(False, reason=f"no foreground: no pixel darker than the T_single level {level:.1f}")
    attempts: list[tuple[int, float]] = []
    for k in cfg.kernels():
        closed = cv2.morphologyEx(gray, cv2.MORPH_CLOSE, close_kernel(k, cfg.close_kernel_shape)) if k > 1 else gray
        box = mask_to_box(closed < level)
        if box is None:
            return ImageLabel(False, attempts=attempts,
                              reason=f"foreground removed by close kernel {k}: every dark region is "
                                     f"narrower than the kernel")
        ratio = float(intersection_area(box, occ_box)) / (box[2] * box[3])
        attempts.append((k, ratio))
        if ratio > cfg.T_rect:
            return ImageLabel(True, box=box, kernel=k, ratio=ratio, attempts=attempts)
    best_k, best = max(attempts, key=lambda a: a[1])
    ks = cfg.kernels()
    return ImageLabel(False, attempts=attempts,
                      reason=f"ratio never exceeded T_rect={cfg.T_rect:g} with close kernels "
                             f"{ks[0]}..{ks[-1]} (best {best:.3f} at kernel {best_k})")


def mean_image(paths: Iterable[Path], progress: bool = False) -> tuple[np.ndarray, tuple[int, int]]:
    """Mean (H, W, 3) float64 of RGB images on the 0..255 scale; InputError on mixed sizes."""
    total, shape, n, first = None, None, 0, None
    for path in tqdm(list(paths), desc="label_boxes: mean", unit="image", disable=not progress):
        rgb = read_rgb(path)
        if total is None:
            total, shape, first = np.zeros(rgb.shape, np.float64), rgb.shape, path
        elif rgb.shape != shape:
            raise InputError(f"{path}: render is {rgb.shape[1]}x{rgb.shape[0]} but {first} is "
                             f"{shape[1]}x{shape[0]}: the watch set mixes render sizes")
        total += rgb
        n += 1
    if n == 0:
        raise InputError("label_boxes: the watch set is empty")
    return total / n, (shape[0], shape[1])


@dataclass
class LabelSet:
    """The labels of a whole watch set."""

    watch: WatchSet
    cfg: LabelConfig
    occ: OccupiedRegion
    labels: list[ImageLabel]
    height: int
    width: int

    @property
    def boxes(self) -> list[list[float] | None]:
        return [lab.box if lab.accepted else None for lab in self.labels]

    @property
    def accepted(self) -> int:
        return sum(lab.accepted for lab in self.labels)


def label_watch(watch_dir: str | os.PathLike, cfg: LabelConfig, progress: bool = True,
                require_accepted: bool = True) -> LabelSet:
    """Eqs. 3 and 4 over a watch folder (see `drwlc.watch.read_watch`).

    InputError if the set is empty, mixes render sizes, its mean image has no occupied
    region, or (with `require_accepted`) not one render passes.
    """
    watch = read_watch(watch_dir)
    paths = [watch.root / name for name in watch.file_names]
    mean, (h, w) = mean_image(paths, progress)
    occ = occupied_region(mean, cfg)
    if occ.box is None:
        raise InputError(f"{watch.root}: the mean of the {len(watch)} renders has no pixel darker than "
                         f"the T_occ level {occ.level:.1f}: no occupied region (is the object rendered?)")
    labels = [label_image(read_rgb(p), occ.box, cfg)
              for p in tqdm(paths, desc="label_boxes", unit="image", disable=not progress)]
    result = LabelSet(watch=watch, cfg=cfg, occ=occ, labels=labels, height=h, width=w)
    if require_accepted and result.accepted == 0:
        reasons = Counter(lab.reason.split(":")[0].split(" (")[0] for lab in labels)
        common = "; ".join(f"{n} x {r}" for r, n in reasons.most_common(3))
        raise InputError(f"{watch.root}: none of the {len(labels)} renders passed the label checks ({common})")
    return result


def build_coco(result: LabelSet) -> CocoBuilder:
    """COCO labels of the accepted renders, file names relative to the watch folder."""
    info = {"description": "drwlc morphological labels (DR-WLC Eqs. 3 and 4)",
            "image_root": str(result.watch.root), "occ_region": result.occ.box,
            "label_params": {f.name: getattr(result.cfg, f.name) for f in fields(LabelConfig)},
            "n_rendered": len(result.labels),
            "n_rejected": len(result.labels) - result.accepted}
    coco = CocoBuilder(info=info)
    for i, (name, vp, lab) in enumerate(zip(result.watch.file_names, result.watch.viewpoints, result.labels)):
        if not lab.accepted:
            continue
        alpha = name.replace("images/", "alpha/", 1)
        extra = {"alpha_file": alpha} if (result.watch.root / alpha).is_file() else {}
        image_id = coco.add_image(name, result.width, result.height, watch_index=result.watch.indices[i], **extra)
        coco.add_annotation(image_id, lab.box, *vp, close_kernel=lab.kernel, occ_ratio=lab.ratio)
    return coco


def rejected_list(result: LabelSet) -> list[dict]:
    """[{file, reason, index, theta, phi, gamma, attempts}] of the rejected renders."""
    out = []
    for i, (name, vp, lab) in enumerate(zip(result.watch.file_names, result.watch.viewpoints, result.labels)):
        if not lab.accepted:
            out.append({"file": name, "reason": lab.reason, "index": result.watch.indices[i],
                        "theta": float(vp[0]), "phi": float(vp[1]), "gamma": float(vp[2]),
                        "attempts": [[k, r] for k, r in lab.attempts]})
    return out


def label_summary(result: LabelSet) -> dict:
    """Counts for metrics.json, available with or without an audit."""
    n, acc = len(result.labels), result.accepted
    grown = sum(1 for lab in result.labels if lab.accepted and lab.kernel != result.cfg.close_kernel)
    return {"n_views": n, "n_accepted": acc, "n_rejected": n - acc, "share_rejected": (n - acc) / n,
            "share_grown_kernel": grown / acc if acc else None}


@dataclass(frozen=True)
class LabelBoxesConfig(LabelConfig):
    """The `label_boxes` section of params.yaml: the thresholds, the audit and the figure."""

    audit: bool = knob(True)             # render the true object at the watch poses and compare boxes
    audit_object: str | None = knob(None)  # URDF of the true object; None: capture.object (skipped for a
    #                                        real capture, capture.source: folder)
    figure_count: int = knob(15, 1, 200)  # renders shown in the labelled figure


def audit_labels(pred_boxes: Sequence, true_boxes: Sequence, iou_good: float = IOU_GOOD) -> dict:
    """Compare the morphological boxes with the true boxes of the same viewpoints.

    `pred_boxes[i]` is the accepted box or None (rejected); `true_boxes[i]` the true
    object's box or None (the object is not in view). Views without a true box are left
    out of the IoU figures and counted in `n_no_object` (`n_false_boxes` of them got a
    box anyway). Over the views with a true box:

    * ``box_iou_mean``, ``box_iou_median``, ``box_iou_min``: over the accepted views only,
      the quality of the boxes the detector will learn from;
    * ``box_iou_mean_all``: rejected views count as IoU 0;
    * ``share_iou_ge_075``: share of all views whose box reaches IoU >= 0.75 (a rejected
      view counts as a miss); ``share_iou_ge_075_accepted``: the same among accepted;
    * ``share_rejected``: share of all views (with or without a true box) rejected.
    """
    if len(pred_boxes) != len(true_boxes):
        raise ValueError(f"{len(pred_boxes)} label boxes but {len(true_boxes)} true boxes")
    n = len(pred_boxes)
    ious, n_missed, n_no_object, n_false = [], 0, 0, 0
    for p, t in zip(pred_boxes, true_boxes):
        if t is None:
            n_no_object += 1
            n_false += p is not None
        elif p is None:
            n_missed += 1
        else:
            ious.append(float(box_iou(p, t)))
    ious_arr = np.asarray(ious)
    n_obj = len(ious) + n_missed
    good = int(np.sum(ious_arr >= iou_good))
    n_rejected = sum(p is None for p in pred_boxes)

    def stat(f):
        return float(f(ious_arr)) if ious_arr.size else None

    return {
        "n_views": n, "n_audited": n_obj, "n_no_object": n_no_object, "n_false_boxes": n_false,
        "box_iou_mean": stat(np.mean), "box_iou_median": stat(np.median), "box_iou_min": stat(np.min),
        "box_iou_mean_all": float(ious_arr.sum() / n_obj) if n_obj else None,
        "share_iou_ge_075": good / n_obj if n_obj else None,
        "share_iou_ge_075_accepted": good / len(ious) if ious else None,
        "share_rejected": n_rejected / n if n else None,
    }


def true_boxes(simulator, viewpoints, size: int, fov_deg: float, batch_size: int = 64,
               progress: bool = True) -> list[list[float] | None]:
    """Boxes of the true object's masks rendered by `simulator` at the same viewpoints.

    `simulator.render_viewpoints(viewpoints, size, fov_deg)` -> (rgb, mask (N, H, W)).
    """
    vp = np.asarray(viewpoints, dtype=np.float64)
    boxes: list[list[float] | None] = []
    with tqdm(total=len(vp), desc="label_boxes: audit", unit="view", disable=not progress) as bar:
        for start in range(0, len(vp), batch_size):
            _, masks = simulator.render_viewpoints(vp[start:start + batch_size], size, fov_deg)
            boxes.extend(mask_to_box(m) for m in np.asarray(masks))
            bar.update(min(batch_size, len(vp) - start))
    return boxes


def figure_indices(n: int, count: int) -> list[int]:
    """Up to `count` indices spread evenly over n renders."""
    return sorted(set(np.linspace(0, n - 1, min(count, n)).round().astype(int).tolist()))


def labelled_figure(result: LabelSet, path: str | os.PathLike, count: int = 15, columns: int = 4,
                    truth: Sequence | None = None) -> None:
    """A PNG grid: the blurred mean image with Occ_region, then renders spread over the set
    with their box (green; a red title when rejected), the true box (dashed blue) when
    given, and Occ_region (dotted orange)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    picks = figure_indices(len(result.labels), count)
    panels = len(picks) + 1
    rows = -(-panels // columns)
    fig = Figure(figsize=(columns * 2.2, rows * 2.4), dpi=100)
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for j, ax in enumerate(axes):
        if j < panels:  # a thin frame shows the image's extent on the white backdrop
            ax.set_xticks([])
            ax.set_yticks([])
            for spine in ax.spines.values():
                spine.set_edgecolor("0.8")
        else:
            ax.axis("off")

    def rect(ax, box, color, style, width=1.2):
        if box is not None:
            x, y, w, h = box
            ax.add_patch(Rectangle((x - 0.5, y - 0.5), w, h, fill=False, edgecolor=color,
                                   linestyle=style, linewidth=width))

    axes[0].imshow(result.occ.gauss, cmap="gray", vmin=0, vmax=255)
    rect(axes[0], result.occ.box, "orange", ":", 1.5)
    axes[0].set_title(f"mean of {len(result.labels)} (Occ)", fontsize=7)
    for ax, i in zip(axes[1:], picks):
        lab, (theta, phi, _) = result.labels[i], result.watch.viewpoints[i]
        ax.imshow(read_rgb(result.watch.root / result.watch.file_names[i]))
        rect(ax, result.occ.box, "orange", ":")
        if truth is not None:
            rect(ax, truth[i], "tab:blue", "--")
        title = f"#{result.watch.indices[i]} θ={theta:.0f} φ={phi:.0f}"
        if lab.accepted:
            rect(ax, lab.box, "lime", "-", 1.5)
            extra = f" k={lab.kernel}"
            if truth is not None and truth[i] is not None:
                extra += f" IoU={float(box_iou(lab.box, truth[i])):.2f}"
            ax.set_title(title + "\n" + extra, fontsize=6)
        else:
            ax.set_title(title + "\nrejected: " + lab.reason.split(":")[0][:28], fontsize=6, color="red")
    fig.suptitle(f"label_boxes: {result.accepted}/{len(result.labels)} accepted", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(path, buf.getvalue())


def run_label_boxes(cfg: LabelBoxesConfig, capture, watch, labels, reports, progress: bool = True) -> dict:
    """The label_boxes stage: Eqs. 3 and 4 over the watch folder `watch`, the COCO labels and the
    rejected list into `labels`, and `reports`/metrics.json + labelled.png (with the audit against
    the true object when there is one: a simulated capture, or `audit_object`). Returns the metrics."""
    result = label_watch(watch, cfg, progress=progress)
    metrics = label_summary(result)
    truth = None
    # A real capture (capture.source: folder) has no true object to render unless audit_object names one.
    if cfg.audit and (cfg.audit_object or capture.source == "simulate"):
        fov = result.watch.meta.get("fov_deg")
        if fov is None:
            raise InputError(f"{Path(watch) / 'watch.json'}: no fov_deg, which label_boxes.audit needs")
        from drwlc.sim import Simulator  # lazy: pybullet only for the audit

        with Simulator(cfg.audit_object or capture.object) as sim:
            truth = true_boxes(sim, result.watch.viewpoints, result.width, fov, progress=progress)
        metrics.update(audit_labels(result.boxes, truth))
    from drwlc.io import write_json

    build_coco(result).write(Path(labels) / "labels.json")
    write_json(Path(labels) / "rejected.json", rejected_list(result))
    write_json(Path(reports) / "metrics.json", metrics)
    labelled_figure(result, Path(reports) / "labelled.png", count=cfg.figure_count, truth=truth)
    return metrics
