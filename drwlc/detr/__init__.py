"""DETR-DR: a DETR detector with viewpoint heads, trained from scratch on NeRF renders.

One concept a module, in the style of the DETR reference implementation:

* `backbone`: a small CNN to stride 2^stages (8 by default);
* `position_encoding`: 2D sine position encoding of the feature map;
* `transformer`: encoder-decoder over the feature tokens and the object queries;
* `model`: `DETRDR`, the network (class, box and pose per query);
* `box_ops`: normalised box conversions and generalized IoU in torch;
* `pose`: the viewpoint encoding the pose head regresses;
* `matcher`: Hungarian matching of queries to ground truth;
* `criterion`: `SetCriterion`, the set loss with switchable terms;
* `augment`, `data`: the training augmentation and datasets;
* `train`, `inference`: the training loop and prediction.
"""
