"""Evaluation: the sets, detection, refinement, scoring, metrics, tables, figures and report of the
paper_set, detect, refine and evaluate stages (`paper_stage`, `detect_stage`, `refine_stage`,
`stage`), and the paper's published numbers."""
