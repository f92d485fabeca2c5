"""The `drwlc` command line (also `python -m drwlc`): the parser, and one exit status for bad input.

    drwlc detect IMAGES_OR_FOLDER... [--model data/check/model.pt | --onnx model.onnx]
                 [--out predictions.json] [--overlay DIR] [--camera camera.json | --fov-deg F]
                 [--bop results.csv --obj-id N] [--refine --nerf data/nerf] [--crop-pose PT] [--score-threshold S]
                 [--top-k K]
    drwlc export --onnx model.onnx [--model data/check/model.pt]
    drwlc score MODEL [--sets clean scenes ...] [--test data/test] [--out metrics.json]
    drwlc summary [--metrics reports/evaluate/metrics.json] [--markdown] [--params params.yaml]
    drwlc repro [STAGES...] [--jobs N]
    drwlc params [--write | --check] [--defaults] [--markdown]
    drwlc dvc-yaml [--write | --check]

Each command is a function of its parsed arguments (`drwlc.cli.detect`, `drwlc.cli.commands`);
an `InputError` anywhere below is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys

from drwlc.cli.commands import export, score, summary
from drwlc.cli.detect import DETECT_EPILOG, detect
from drwlc.cli.detector import DEFAULT_MODEL
from drwlc.cli.pipeline_files import dvc_yaml_file, params_file
from drwlc.cli.repro import repro
from drwlc.core.errors import InputError
from drwlc.detr.inference import DEFAULT_TOP_K


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drwlc", description="drwlc: detect one object and its viewpoint "
                                     "(theta, phi, gamma) with a model the DVC pipeline trained.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    d = sub.add_parser("detect", help="detect the object and its pose in images", epilog=DETECT_EPILOG,
                       description="Detect the object and its viewpoint in images of any size.",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("inputs", nargs="+", metavar="IMAGES", help="image files and/or folders of images")
    d.add_argument("--model", default=None, metavar="PT", help=f"DETR-DR checkpoint (default {DEFAULT_MODEL})")
    d.add_argument("--onnx", default=None, metavar="FILE", help="run a `drwlc export` model with onnxruntime")
    d.add_argument("--out", default="predictions.json", metavar="JSON",
                   help="COCO results to write (default predictions.json)")
    d.add_argument("--overlay", default=None, metavar="DIR", help="write the images with boxes and poses drawn")
    d.add_argument("--nerf", default=None, metavar="DIR", help="nerf_fit output (data/nerf): render inset")
    d.add_argument("--refine", action="store_true", help="refine the best detection through --nerf")
    d.add_argument("--crop-pose", default=None, metavar="PT",
                   help="crop pose model (data/crop_pose/model.pt): PnP pose")
    d.add_argument("--fov-deg", type=float, default=None, metavar="DEG",
                   help="horizontal field of view of the images' camera")
    d.add_argument("--camera", default=None, metavar="JSON", help="the images' intrinsics (OpenCV or NeRF keys)")
    d.add_argument("--bop", default=None, metavar="CSV", help="also write BOP results (t in mm)")
    d.add_argument("--obj-id", type=int, default=None, metavar="N", help="the object's BOP id (needed with --bop)")
    d.add_argument("--score-threshold", type=float, default=0.5, metavar="S",
                   help="drop detections scored below S (default 0.5)")
    d.add_argument("--top-k", type=int, default=DEFAULT_TOP_K, metavar="K",
                   help=f"keep at most K detections an image (default {DEFAULT_TOP_K})")
    d.set_defaults(func=detect)
    e = sub.add_parser("export", help="export a model as ONNX (for detect --onnx)",
                       description="Write a DETR-DR checkpoint as ONNX (same outputs to 1e-4).")
    e.add_argument("--onnx", required=True, metavar="FILE", help="the .onnx file to write")
    e.add_argument("--model", default=DEFAULT_MODEL, metavar="PT", help=f"checkpoint (default {DEFAULT_MODEL})")
    e.set_defaults(func=export)
    c = sub.add_parser("score", help="score a model on the test sets, as evaluate does",
                       description="Score a DETR-DR checkpoint on test sets with exact ground truth (no refinement).")
    c.add_argument("model", metavar="PT", help="the checkpoint, e.g. data/check/model.pt")
    c.add_argument("--sets", nargs="+", default=["clean", "scenes"], metavar="SET",
                   help="test sets (default clean scenes)")
    c.add_argument("--test", default="data/test", metavar="DIR", help="the testsets stage's folder (default data/test)")
    c.add_argument("--out", default=None, metavar="JSON", help="also write every metric a set as JSON")
    c.add_argument("--params", default="params.yaml", metavar="YAML",
                   help="detection knobs (default params.yaml)")
    c.set_defaults(func=score)
    s = sub.add_parser("summary", help="print the headline numbers of evaluate",
                       description="The headline numbers of the last evaluate run.")
    s.add_argument("--metrics", default="reports/evaluate/metrics.json", metavar="JSON",
                   help="evaluate's metrics.json (default in reports/evaluate)")
    s.add_argument("--markdown", action="store_true", help="print the README's results table")
    s.add_argument("--params", default="params.yaml", metavar="YAML",
                   help="for the paper's strategy (default params.yaml)")
    s.set_defaults(func=summary)
    r = sub.add_parser("repro", help="dvc repro with independent stages on every core at once",
                       description="Run the pipeline as `dvc repro` does (the same stages, the same dvc.lock), "
                       "independent stages side by side, at most --jobs cores busy; then `dvc repro`.")
    r.add_argument("targets", nargs="*", metavar="STAGE", help="stages to bring up to date (default: all)")
    r.add_argument("--jobs", type=int, default=None, metavar="N", help="cores to fill (default: the machine's)")
    r.add_argument("--params", default="params.yaml", metavar="YAML",
                   help="a stage takes its section's nproc cores (default params.yaml)")
    r.set_defaults(func=repro)
    p = sub.add_parser("params", help="write params.yaml from the config dataclasses (or check it)",
                       description="params.yaml from each setting's one declaration, its config dataclass: "
                       "the values of the file kept, comments, ranges and order written afresh.")
    p.add_argument("--file", default="params.yaml", metavar="YAML", help="the parameters file (default params.yaml)")
    p.add_argument("--defaults", action="store_true", help="the dataclasses' defaults, not the file's values")
    p.add_argument("--markdown", action="store_true",
                   help="docs/params.md: every setting, fixed ones too")
    _write_or_check(p)
    p.set_defaults(func=params_file)
    y = sub.add_parser("dvc-yaml", help="write dvc.yaml from the stage registry (or check it)",
                       description="dvc.yaml from drwlc/pipeline/stages.py: code deps from each script's "
                       "imports, params from params.yaml's sections.")
    y.add_argument("--root", default=".", metavar="DIR", help="the repository (default .)")
    _write_or_check(y)
    y.set_defaults(func=dvc_yaml_file)
    return parser


def _write_or_check(p: argparse.ArgumentParser) -> None:
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="write the file")
    mode.add_argument("--check", action="store_true", help="exit 1 if the file is not what would be written")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
