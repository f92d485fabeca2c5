"""DETR-DR as ONNX: export a checkpoint, and run the exported file with onnxruntime.

`export_onnx` writes the network's last decoder layer (``pred_logits`` (B, Q, K + 1),
``pred_boxes`` (B, Q, 4), ``pred_pose`` (B, Q, D): `DETRDR.forward`'s outputs without
``aux_outputs``) for ``images`` (B, 3, S, S) floats in [0, 1], with a dynamic batch axis, through
torch's TorchScript exporter (``dynamo=False``: it needs no extra package and handles this
network exactly; opset `OPSET`). What inference needs besides the weights (model config,
category ids, the training camera's ``fov_deg``, steps) rides in the file's metadata
(``metadata_props["drwlc"]``, JSON), so the ``.onnx`` file is self-contained.

`OnnxDETR` runs such a file with onnxruntime (CPU, one thread by default) and answers like a
`DETRDR` in eval mode, so `drwlc.detr.inference.predict` and `drwlc detect --onnx` use it as
they use the torch model.

No stage imports this module, so it is no stage's dependency in dvc.yaml: changing it re-runs
nothing. Using the file without drwlc (onnxruntime alone: the input, the outputs, the pose
code): the README's "ONNX outside drwlc".
"""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from drwlc.core.errors import InputError
from drwlc.detr.checkpoint import current_model_config
from drwlc.detr.pose import RegressPose

OPSET = 17
OUTPUTS = ("pred_logits", "pred_boxes", "pred_pose")
INPUT = "images"
METADATA_KEY = "drwlc"


class LastLayer(nn.Module):
    """A DETRDR whose forward returns the last layer's three outputs as a tuple (ONNX outputs)."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, images: torch.Tensor):
        out = self.model(images)
        return tuple(out[k] for k in OUTPUTS)


def model_metadata(model) -> dict:
    """What `OnnxDETR` needs besides the weights, from a loaded model (`load_model`)."""
    return {"format": "drwlc-detr-dr-onnx/1", "model_config": dict(model.config),
            "category_ids": list(getattr(model, "category_ids", range(1, model.num_classes + 1))),
            "categories": list(getattr(model, "categories", [])),
            "trained_steps": int(getattr(model, "trained_steps", 0)), "meta": dict(getattr(model, "meta", {}) or {})}


def export_onnx(model, path: str | os.PathLike, opset: int = OPSET) -> Path:
    """Write `model` (a DETRDR) as ONNX at `path`, atomically; InputError (one line) when it cannot
    be exported, and then nothing is written."""
    import onnx

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = model.cpu().eval()
    size = int(model.config["input_size"])
    dummy = torch.rand(2, 3, size, size, generator=torch.Generator().manual_seed(0))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")  # the legacy exporter's deprecation and tracer notes
                torch.onnx.export(LastLayer(model), (dummy,), tmp, dynamo=False, opset_version=opset,
                                  input_names=[INPUT], output_names=list(OUTPUTS),
                                  dynamic_axes={name: {0: "batch"} for name in (INPUT, *OUTPUTS)})
            proto = onnx.load(tmp)
            entry = proto.metadata_props.add()
            entry.key, entry.value = METADATA_KEY, json.dumps(model_metadata(model))
            onnx.checker.check_model(proto)
            onnx.save(proto, tmp)
        except InputError:
            raise
        except Exception as e:  # the exporter raises many kinds; the user gets one line
            msg = " ".join(str(e).split())[:200]
            raise InputError(f"{path}: the model cannot be exported to ONNX ({type(e).__name__}: {msg})") from None
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def export_checkpoint(checkpoint: str | os.PathLike, out: str | os.PathLike, opset: int = OPSET) -> Path:
    """`export_onnx` of a learn or check checkpoint."""
    from drwlc.detr.inference import load_model

    return export_onnx(load_model(checkpoint), out, opset)


def _onnxruntime():
    try:
        import onnxruntime
    except ImportError:
        raise InputError("onnxruntime is not installed (pip install -r requirements.txt)") from None
    return onnxruntime


def session(path: str | os.PathLike, threads: int = 1):
    """An onnxruntime CPU session of `path` with `threads` intra-op threads (one inter-op)."""
    ort = _onnxruntime()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = int(threads)
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as e:
        raise InputError(f"{path}: onnxruntime cannot load this model ({type(e).__name__})") from None


class OnnxDETR:
    """An exported DETR-DR run by onnxruntime, with the interface `predict` uses of a DETRDR:
    ``config``, ``num_classes``, ``category_ids``, ``categories``, ``fov_deg``, ``render_size``,
    ``trained_steps``, ``meta``; calling it on images (B, 3, S, S) in [0, 1] returns
    {pred_logits, pred_boxes, pred_pose} as torch tensors; ``decode_pose`` as DETRDR's."""

    training = False

    def __init__(self, path: str | os.PathLike, threads: int = 1):
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: ONNX model not found")
        self.path = path
        self.session = session(path, threads)
        meta = self.session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
        if meta is None:
            raise InputError(f"{path}: not a drwlc export (no '{METADATA_KEY}' metadata; use `drwlc export --onnx`)")
        info = json.loads(meta)
        self.config = current_model_config(info["model_config"], path)
        self.num_classes = int(self.config["num_classes"])
        self.gamma_ref = float(self.config["gamma_ref"])
        self.pose_code = RegressPose(self.gamma_ref)
        self.category_ids = list(info["category_ids"])
        self.categories = list(info.get("categories", []))
        self.trained_steps = int(info.get("trained_steps", 0))
        self.meta = dict(info.get("meta") or {})
        self.fov_deg = self.meta.get("fov_deg")
        self.render_size = self.meta.get("render_size")

    def eval(self) -> "OnnxDETR":
        return self

    def train(self, mode: bool = True) -> "OnnxDETR":
        return self

    def to(self, device) -> "OnnxDETR":
        return self

    def parameters(self):
        """No torch parameters: one empty CPU tensor, so callers that take the device of the first
        parameter (`predict`) feed it CPU tensors."""
        return iter([torch.empty(0)])

    def run(self, images: np.ndarray) -> dict:
        """float32 (B, 3, S, S) in [0, 1] -> {name: numpy array} of the three outputs."""
        x = np.ascontiguousarray(images, dtype=np.float32)
        return dict(zip(OUTPUTS, self.session.run(list(OUTPUTS), {INPUT: x})))

    def __call__(self, images: torch.Tensor) -> dict:
        out = self.run(images.detach().cpu().numpy())
        return {k: torch.from_numpy(v) for k, v in out.items()}

    def decode_pose(self, raw: torch.Tensor) -> torch.Tensor:
        return self.pose_code.decode(raw)


def load_onnx(path: str | os.PathLike, threads: int = 1) -> OnnxDETR:
    return OnnxDETR(path, threads)
