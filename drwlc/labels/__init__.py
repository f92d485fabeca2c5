"""Labelling: the paper's morphological boxes (Eqs. 3 and 4) of the watch set, their audit and figure."""
