"""The `drwlc` command line (detect, export, score, summary) and `drwlc.Detector`, the library face."""
