"""The live viewer on a third-party model (neck6d): its bone meshes arrive in the Scene message and are drawn."""

from __future__ import annotations

import base64
import io
from collections.abc import Callable

import pytest
from e2e_support import Viewer

pytestmark = pytest.mark.e2e


def test_viewer_draws_neck6d_from_the_meshes_in_its_scene(open_viewer: Callable[..., Viewer]) -> None:
    from PIL import Image, ImageStat

    from neckhead.biomech.registry import load_registered

    model = load_registered("neck6d")
    v = open_viewer(model="neck6d", controller="oracle", scenario="tilt_left_25")
    scene = v.hook("scene")
    assert scene["meshes"] == model.mj.nmesh == 15
    assert scene["meshGeomsDrawn"] == model.mj.nmesh  # every bone, none skipped for missing data
    assert scene["muscles"] == 72 and {"skull", "cerv1", "cerv7", "spine"} <= set(scene["bodies"])
    v.wait_until(lambda: v.hook("renders") > 3, 10.0, "the view drawn a few times")
    v.wait_until(lambda: v.frame["headErrorDeg"] < 5.0, 10.0, "the head on the (scaled) target")
    png = base64.b64decode(v.hook("canvasSnapshot()").split(",", 1)[1])
    img = Image.open(io.BytesIO(png)).convert("RGBA")
    white = Image.new("RGBA", img.size, (255, 255, 255, 255))
    stddev = ImageStat.Stat(Image.alpha_composite(white, img).convert("L")).stddev[0]
    v.screenshot("test_viewer_draws_neck6d_from_the_meshes_in_its_scene")
    assert stddev > 12.0, f"the canvas looks blank (luminance stddev {stddev:.1f})"
