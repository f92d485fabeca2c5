"""`drwlc params` and `drwlc dvc-yaml`: params.yaml and dvc.yaml written from their one source.

    drwlc params [--write | --check] [--defaults]   params.yaml from the config dataclasses
    drwlc params --markdown [--write | --check]     docs/params.md: every setting, the fixed ones too
    drwlc dvc-yaml [--write | --check]              dvc.yaml from the stage registry

Without --write or --check the text is printed. --check exits 1 and prints each line that
differs when the file is not what would be written (the suite runs both on the repository).
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from drwlc.core.io import atomic_write_text


def _finish(args, path: Path, text: str, diffs: list[str]) -> int:
    if args.check:
        for line in diffs[:20]:
            print(line)
        if diffs:
            again = f"drwlc {args.command}{' --markdown' if getattr(args, 'markdown', False) else ''} --write"
            print(f"{path} is not what `drwlc {args.command}` writes: run `{again}`", file=sys.stderr)
        return 1 if diffs else 0
    if args.write:
        atomic_write_text(path, text)
        print(f"wrote {path}")
        return 0
    sys.stdout.write(text)
    return 0


def params_file(args) -> int:
    from drwlc.pipeline import params_yaml

    if args.markdown:
        path = Path(args.file).parent / "docs" / "params.md"
        text = params_yaml.reference()
        have = path.read_text() if path.is_file() else ""
        diffs = [f"{path}: not what `drwlc params --markdown` writes"] if args.check and have != text else []
        return _finish(args, path, text, diffs)
    path = Path(args.file)
    values = None if args.defaults or not path.is_file() else (yaml.safe_load(path.read_text()) or {})
    text = params_yaml.render(values)
    diffs = params_yaml.check(path, defaults=args.defaults) if args.check else []
    return _finish(args, path, text, diffs)


def dvc_yaml_file(args) -> int:
    from drwlc.pipeline import dvc_yaml

    root = Path(args.root)
    text = dvc_yaml.render(root)
    diffs = dvc_yaml.check(root) if args.check else []
    return _finish(args, root / "dvc.yaml", text, diffs)
