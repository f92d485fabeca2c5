"""The one training loop (`trainer`) that learn, check, nerf_fit and crop_pose fill in with their
model, data and loss, and what it is made of: the process context and machine settings (`dist`),
checkpoints with one resume policy, the learning-rate schedule, the guarded optimiser step,
the loggers and the batch prefetch; and the convolution blocks DETR-DR's backbone and CoordNet
are built of (`blocks`).

Nothing here parses params.yaml: a stage builds its task from its config; the trainer reads
only how a run executes (`dist.Execution.of`) and the resume policy's fields of it.
"""
