"""DVC stage `testsets`: the test sets with exact ground truth (`drwlc.testsets.stage`): from the
simulator's object at the rig radius the capture recorded (`--rig`, its transforms.json), and
from a real capture's held-out frames (`--heldout`)."""

from drwlc.capture.config import CaptureConfig
from drwlc.core.machine import machine
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.testsets.config import TestsetsConfig
from drwlc.testsets.stage import run_testsets


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "rig", "heldout", "out", argv=argv)
    written = run_testsets(load_config(args.params, "testsets", TestsetsConfig),
                           load_config(args.params, "capture", CaptureConfig), args.rig, args.out, args.heldout,
                           workers=machine().workers)
    print(f"testsets: {', '.join(written) or 'no sets'} -> {args.out}")


if __name__ == "__main__":
    run_stage(main)
