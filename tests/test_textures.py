"""Procedural textures: every kind draws a structured image from the generator alone, and
nothing in the training composites touches the photographs shipped inside Python packages."""

import subprocess
import sys

import numpy as np
import pytest

from drwlc.composite import textures
from drwlc.composite.light import colour_jitter


@pytest.mark.parametrize("kind", textures.KINDS)
def test_each_kind_is_an_image_with_structure(kind):
    rng = np.random.default_rng(1)
    out = [textures.texture(40, 56, rng, (kind,)) for _ in range(6)]
    assert all(o.shape == (40, 56, 3) and o.dtype == np.uint8 for o in out)
    assert len({o.tobytes() for o in out}) == 6            # a new draw every call
    if kind != "colour":
        assert max(float(o.std()) for o in out) > 10      # edges, stripes, ramps: not a flat fill


def test_a_seed_draws_the_same_texture_and_tiny_sizes_work():
    a = textures.texture(33, 21, np.random.default_rng(7))
    b = textures.texture(33, 21, np.random.default_rng(7))
    assert np.array_equal(a, b)
    for h, w in [(2, 2), (3, 40), (5, 5)]:
        for kind in textures.KINDS:
            assert textures.texture(h, w, np.random.default_rng(0), (kind,)).shape == (h, w, 3)


def test_colour_jitter_strength_zero_is_identity_and_keeps_the_shape():
    rgb = textures.texture(20, 30, np.random.default_rng(2))
    assert colour_jitter(rgb, np.random.default_rng(0), 0.0) is rgb
    jittered = colour_jitter(rgb, np.random.default_rng(0), 0.8)
    assert jittered.shape == rgb.shape and jittered.dtype == np.uint8 and not np.array_equal(jittered, rgb)


def test_composites_never_load_packaged_photographs():
    """skimage.data, matplotlib's sample_data and sklearn's images are evaluation-only: the
    augmentation modules, Checking's composites and the crop pose model's crops must not even
    import those packages."""
    code = ("import sys, numpy as np, drwlc.composite.textures; "
            "from drwlc.composite import backgrounds, light, noise, occluders, paste; "
            "import drwlc.check.composite as c, drwlc.croppose.augment as a; "
            "from drwlc.check.config import CompositeConfig; from drwlc.croppose.config import CropPoseConfig; "
            "c.compose(c.draw_background([np.zeros((8, 8, 3), np.uint8)], 32, np.random.default_rng(0), 0.4), [], "
            "np.random.default_rng(0), CompositeConfig()); "
            "a.composite(np.zeros((16, 16, 3), np.float32), np.ones((16, 16), np.float32), [], "
            "np.random.default_rng(0), CropPoseConfig(procedural=1.0, occluder=1.0, shadow=1.0)); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('skimage', 'matplotlib', 'sklearn')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
