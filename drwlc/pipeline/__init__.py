"""The DVC pipeline as data: params.yaml's sections, the stage registry, and the two files written from them.

    sections.py     each params.yaml section and the config dataclass that declares it
    params_yaml.py  params.yaml written from those dataclasses (`drwlc params`)
    stages.py       the stage registry: script, inputs, outputs, params, metrics, plots
    code_deps.py    the drwlc modules a stage script can import (its code deps)
    dvc_yaml.py     dvc.yaml written from the registry (`drwlc dvc-yaml`)
"""
