"""The `check` section of params.yaml: every knob of the Checking stage, with its range."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from drwlc.check.composite import CompositeConfig
from drwlc.cli_support import check_known, check_range
from drwlc.errors import InputError

POSE_LOSSES = ("iou", "code", "iou+code")
WHERE = "params.yaml: check"


@dataclass
class CheckConfig:
    seed: int = 0
    device: str = "auto"            # auto | cpu | cuda
    threads: int = 1                # CPU threads per process; 0: torch's default
    steps: int = 500
    R: int = 2000                   # random viewpoints rendered from the NerfTree over the run (paper: 5000)
    pool_size: int = 64             # renders held at once; refreshed render_batch at a time
    render_batch: int = 16          # views rendered per call (batched rendering)
    render_size: object = None      # px; null: the watch renders' size
    fov_deg: object = None          # null: the watch renders' field of view
    gamma_min: float = 0.85         # random distance range, as a multiple of the rig radius
    gamma_max: float = 1.15
    pose_batch: int = 16            # clean renders a step (pose branches only)
    composite_batch: int = 16       # composites a step (detection branches only)
    pose_augment: bool = True       # learn's scale / shift / background augmentation on the renders
    lr: float = 1e-4
    lr_min_ratio: float = 0.1
    warmup_steps: int = 20
    weight_decay: float = 1e-4
    grad_clip: float = 0.1
    pose_loss: str = "iou"          # iou (Eq. 5), code (learn's L1 of the pose code) or iou+code
    w_iou: float = 2.0
    w_code: float = 2.0
    w_gamma: float = 2.0            # L1 of gamma / gamma_ref
    phi_offset: float = 0.0         # degrees added to both elevations in Eq. 5 (0: the paper's)
    w_ce: float = 1.0
    w_giou: float = 2.0
    w_bbox: float = 0.0             # the paper trains composites with GIoU and class only
    render_detection: bool = False  # also train the detection branches on the clean renders (not the paper's)
    composite_pose: bool = False    # also train the pose branches on the composites (not the paper's)
    eos_coef: float = 0.1
    checkpoint_every: int = 100
    log_every: int = 10
    composite: CompositeConfig = field(default_factory=CompositeConfig)

    @classmethod
    def from_params(cls, p: dict | None) -> "CheckConfig":
        p = dict(p or {})
        check_known(p, [f.name for f in fields(cls)], WHERE)
        comp = p.pop("composite", None) or {}
        if not isinstance(comp, dict):
            raise InputError(f"{WHERE}.composite must be a mapping")
        check_known(comp, [f.name for f in fields(CompositeConfig)], f"{WHERE}.composite")
        cfg = cls(**p, composite=CompositeConfig(**comp))
        cfg.validate()
        return cfg

    def validate(self) -> None:
        c = lambda name, lo, hi, kind=float: check_range(f"check.{name}", getattr(self, name), lo, hi, kind)  # noqa: E731
        c("seed", 0, 2**31 - 1, int)
        c("threads", 0, 1024, int)
        c("steps", 1, 10**8, int)
        c("R", 1, 10**9, int)
        c("pool_size", 1, 100000, int)
        c("render_batch", 1, 4096, int)
        c("gamma_min", 0.05, 100.0)
        c("gamma_max", 0.05, 100.0)
        c("pose_batch", 0, 4096, int)
        c("composite_batch", 0, 4096, int)
        for name in ("lr", "weight_decay", "grad_clip", "w_iou", "w_code", "w_gamma", "w_ce", "w_giou", "w_bbox"):
            c(name, 0.0, 1e6)
        c("lr_min_ratio", 0.0, 1.0)
        c("warmup_steps", 0, 10**8, int)
        c("phi_offset", 0.0, 90.0)
        c("eos_coef", 0.0, 1.0)
        c("checkpoint_every", 1, 10**8, int)
        c("log_every", 1, 10**8, int)
        if self.render_size is not None:
            c("render_size", 16, 4096, int)
        if self.fov_deg is not None:
            c("fov_deg", 1.0, 179.0)
        if self.device not in ("auto", "cpu", "cuda"):
            raise InputError(f"{WHERE}.device={self.device!r} must be auto, cpu or cuda")
        if self.gamma_min > self.gamma_max:
            raise InputError(f"{WHERE}.gamma_min={self.gamma_min} is larger than check.gamma_max={self.gamma_max}")
        if self.pose_loss not in POSE_LOSSES:
            raise InputError(f"{WHERE}.pose_loss={self.pose_loss!r} must be one of {', '.join(POSE_LOSSES)}")
        for flag in ("render_detection", "composite_pose"):
            if not isinstance(getattr(self, flag), bool):
                raise InputError(f"{WHERE}.{flag}={getattr(self, flag)!r} must be true or false")
        if not isinstance(self.pose_augment, bool):
            raise InputError(f"{WHERE}.pose_augment={self.pose_augment!r} must be true or false")
        if self.pose_batch == 0 and self.composite_batch == 0:
            raise InputError(f"{WHERE}: pose_batch and composite_batch are both 0; nothing to train")
        if self.R < self.pool_size:
            raise InputError(f"{WHERE}.R={self.R} is smaller than check.pool_size={self.pool_size}")
        self.composite.validate(f"{WHERE}.composite")

    def to_dict(self) -> dict:
        return asdict(self)


# What changes how a run executes, not what it computes: a checkpoint written under other
# values of these is still resumed (raising `steps` continues a finished run).
EXECUTION_KEYS = ("device", "threads", "checkpoint_every", "log_every", "steps")


def resume_mismatch(old: dict, new: dict) -> str | None:
    """The first knob that differs between a checkpoint's config and this run's, or None."""
    for key, value in new.items():
        if key in EXECUTION_KEYS:
            continue
        if isinstance(value, dict):
            for sub, v in value.items():
                if (old.get(key) or {}).get(sub) != v:
                    return f"check.{key}.{sub}={(old.get(key) or {}).get(sub)!r} (now {v!r})"
        elif old.get(key) != value:
            return f"check.{key}={old.get(key)!r} (now {value!r})"
    return None
