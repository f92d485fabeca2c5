"""The machine settings of the evaluation's stages: torch threads and forked workers.

They change no output byte (`drwlc.core.forked`), so they are this machine's, not the method's;
`machine_settings` is the one place that reads them (today from params.yaml's evaluate and
refine sections, as their stages load them).
"""

from __future__ import annotations

from dataclasses import dataclass

from drwlc.evaluation.config import EvaluateConfig


@dataclass(frozen=True)
class Machine:
    """Torch threads of every stage (``evaluate.threads``), processes detecting and scoring
    (``evaluate.workers``) and refining (``refine.workers``)."""

    threads: int = 1
    workers: int = 1
    refine_workers: int = 1


def machine_settings(evaluate: EvaluateConfig, refine=None) -> Machine:
    """The settings of the evaluate section and of the refine section (a `drwlc.refine.RefineConfig`,
    or None where a stage refines nothing: one worker)."""
    return Machine(evaluate.threads, evaluate.workers, refine.workers if refine is not None else 1)
