"""DVC stage `capture`: the rig capture (simulated by default, a user's folder, or photos alone)."""

from drwlc.capture.config import CaptureConfig
from drwlc.capture.stage import run_capture
from drwlc.core.machine import machine
from drwlc.core.stage import load_config, run_stage, stage_arguments


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "rig", "rig_gt", "heldout", "sheet", "sfm", "report", argv=argv)
    run_capture(load_config(args.params, "capture", CaptureConfig), args.rig, args.rig_gt, args.heldout, args.sheet,
                sfm=args.sfm, report=args.report, progress=not args.no_progress, workers=machine().workers)


if __name__ == "__main__":
    run_stage(main)
