"""What every training loop shares (learn, check, nerf_fit): the process context, checkpoints
with one resume policy, the learning-rate schedule, the guarded optimiser step and the logger;
and the convolution blocks DETR-DR's backbone and CoordNet are built of.

Nothing here parses a config: callers pass numbers and objects, as DETR's engine does.
"""
