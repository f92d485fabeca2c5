"""DVC stage `backgrounds`: unlabeled environment images without the object, in rooms sized to
the rig radius the capture recorded (`--rig`, its transforms.json)."""

from drwlc.capture.config import CaptureConfig
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.sim.backgrounds import BackgroundsConfig, run_backgrounds


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "rig", "out", argv=argv)
    run_backgrounds(load_config(args.params, "backgrounds", BackgroundsConfig),
                    load_config(args.params, "capture", CaptureConfig), args.rig, args.out)


if __name__ == "__main__":
    run_stage(main)
