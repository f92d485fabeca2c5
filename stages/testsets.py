"""DVC stage `testsets`: held-out `clean`, `scenes` and `shadows` sets with exact ground truth,
at the rig radius the capture recorded (`--rig`, its transforms.json)."""

from drwlc.cli_support import load_config, run_stage, stage_arguments
from drwlc.rig import CaptureConfig
from drwlc.scenes import TestsetsConfig
from drwlc.testsets import run_testsets


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "rig", "out", argv=argv)
    run_testsets(load_config(args.params, "testsets", TestsetsConfig),
                 load_config(args.params, "capture", CaptureConfig), args.rig, args.out)


if __name__ == "__main__":
    run_stage(main)
