"""What every part shares: config sections and their checks, one-line input errors, atomic
files, random streams and the stage scripts' helpers."""
