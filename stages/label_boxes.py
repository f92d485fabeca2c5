"""DVC stage `label_boxes`: morphological boxes (Eqs. 3, 4) of the watch set, as COCO, and their audit."""

from drwlc.capture.config import CaptureConfig
from drwlc.core.machine import machine
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.labels.config import LabelBoxesConfig
from drwlc.labels.stage import run_label_boxes


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "watch", "labels", "reports", argv=argv)
    m = run_label_boxes(load_config(args.params, "label_boxes", LabelBoxesConfig),
                        load_config(args.params, "capture", CaptureConfig), args.watch, args.labels, args.reports,
                        progress=not args.no_progress, workers=machine().workers)
    print(f"label_boxes: {m['n_accepted']}/{m['n_views']} accepted -> {args.labels}")


if __name__ == "__main__":
    run_stage(main)
