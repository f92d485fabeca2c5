"""File formats: COCO, BOP, PLY, transforms.json, camera files and the user's own labelled sets."""
