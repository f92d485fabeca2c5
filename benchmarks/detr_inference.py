"""DETR-DR inference throughput, torch against onnxruntime, side by side in one run.

    python benchmarks/detr_inference.py [--size 64] [--batch 1 32] [--seconds 3] [--threads 1]
                                        [--model data/check/model.pt] [--end-to-end] [--image 640 480]

Builds the default model (`drwlc.detr.config.ModelConfig`, random weights: speed does not
depend on them) at the requested input size, or loads `--model`, exports it to a temporary
ONNX file (`drwlc.detr.onnx`), and times both runtimes with the same number of threads
(torch.set_num_threads and onnxruntime's intra_op_num_threads): for each batch size, after a
warm-up of each, the two alternate call by call for about `--seconds` each (so load from
other jobs on shared cores hits both alike), and the median call counts. Prints one JSON line
per runtime and batch ({"benchmark", "runtime", "input_size", "batch", "params", "threads",
"images_per_s", "ms_per_batch"}) and one per batch with the ratio
{"benchmark": "detr_inference_ratio", "batch", "torch_images_per_s", "onnxruntime_images_per_s",
"onnxruntime_over_torch"}. `--end-to-end` times `drwlc.detr.inference.predict` on uint8 images
instead (letterbox resize and result decoding included). `--image W H` times detection of one
W x H image at its own resolution (`drwlc.detr.multiscale.detect` with evaluate's default
`detection`: the whole image, its tiles, the crop re-detection) with both runtimes, and prints
{"benchmark": "detect_image", "runtime", "width", "height", "windows", "ms_per_image"} (the budget:
a 640 x 480 image within 500 ms on one core).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from drwlc.detr.config import ModelConfig
from drwlc.detr.inference import load_model, predict
from drwlc.detr.model import DETRDR, count_parameters
from drwlc.detr.multiscale import MultiScaleConfig, detect, tiles
from drwlc.detr.onnx import export_onnx, load_onnx


def alternate(calls: dict, seconds: float, min_calls: int = 5) -> dict:
    """{name: median seconds a call}: the calls run in turn until each has had `seconds`."""
    for f in calls.values():
        f()  # warm-up
    times = {name: [] for name in calls}
    while min(sum(t) for t in times.values()) < seconds or min(len(t) for t in times.values()) < min_calls:
        for name, f in calls.items():
            start = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - start)
    return {name: float(np.median(t)) for name, t in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=ModelConfig().input_size, help="input size of the random model")
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 32])
    ap.add_argument("--seconds", type=float, default=3.0, help="timed seconds for each runtime and batch")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--model", default=None, help="a DETR-DR checkpoint instead of the random default model")
    ap.add_argument("--end-to-end", action="store_true")
    ap.add_argument("--image", type=int, nargs=2, default=None, metavar=("W", "H"),
                    help="time detection of one W x H image at its own resolution instead")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.model:
        model = load_model(args.model)
    else:
        model = DETRDR(dataclasses.replace(ModelConfig(), input_size=args.size, gamma_ref=1.3)).eval()
    size = int(model.config["input_size"])
    with tempfile.TemporaryDirectory() as tmp:
        runner = load_onnx(export_onnx(model, Path(tmp) / "model.onnx"), threads=args.threads)
        rng = np.random.default_rng(0)
        if args.image:
            detect_image(model, runner, *args.image, args.seconds, rng)
            return
        name = "detr_inference" + ("_end_to_end" if args.end_to_end else "")
        for batch in args.batch:
            if args.end_to_end:
                images = [(rng.uniform(size=(size, size, 3)) * 255).astype(np.uint8) for _ in range(batch)]
                calls = {r: (lambda m=m: predict(m, images, score_threshold=0.0, top_k=8, batch_size=batch))
                         for r, m in (("torch", model), ("onnxruntime", runner))}
            else:
                x = torch.rand(batch, 3, size, size)
                xn = x.numpy()

                def run_torch():
                    with torch.inference_mode():
                        model(x)

                calls = {"torch": run_torch, "onnxruntime": lambda: runner.run(xn)}
            per_call = alternate(calls, args.seconds)
            for runtime, seconds in per_call.items():
                print(json.dumps({"benchmark": name, "runtime": runtime, "input_size": size, "batch": batch,
                                  "params": count_parameters(model), "threads": args.threads,
                                  "images_per_s": round(batch / seconds, 1), "ms_per_batch": round(seconds * 1000, 2)}))
            print(json.dumps({"benchmark": name + "_ratio", "batch": batch,
                              "torch_images_per_s": round(batch / per_call["torch"], 1),
                              "onnxruntime_images_per_s": round(batch / per_call["onnxruntime"], 1),
                              "onnxruntime_over_torch": round(per_call["torch"] / per_call["onnxruntime"], 2)}),
                  flush=True)


def detect_image(model, runner, width: int, height: int, seconds: float, rng) -> None:
    """One line a runtime: the median time to detect in a width x height image at its own resolution."""
    image = (rng.uniform(size=(height, width, 3)) * 255).astype(np.uint8)
    cfg = MultiScaleConfig()
    n = 1 + len(tiles(image, int(model.config["input_size"]), cfg)[1])
    calls = {r: (lambda m=m: detect(m, image, cfg, score_threshold=0.05)) for r, m in (("torch", model),
                                                                                         ("onnxruntime", runner))}
    for runtime, took in alternate(calls, seconds).items():
        print(json.dumps({"benchmark": "detect_image", "runtime": runtime, "width": width, "height": height,
                          "windows": n, "ms_per_image": round(took * 1000, 1)}), flush=True)


if __name__ == "__main__":
    main()
