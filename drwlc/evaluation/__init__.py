"""Evaluation: the sets, scoring, metrics, tables, figures and report of the evaluate stage, and the
paper's published numbers."""
