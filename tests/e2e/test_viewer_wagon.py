"""The viewer's wagon controls, its camera (framing, following the wagon) and its activation colours, in a real
browser against the real services (conftest.py). Asserted from the frames the page received and the drawn scene's
state, not from pixels; each test leaves a screenshot in out/e2e/<test name>.png."""

from __future__ import annotations

import math
from collections.abc import Callable
from statistics import median

import pytest
from e2e_support import Viewer

pytestmark = pytest.mark.e2e

OpenViewer = Callable[..., Viewer]


def set_slider(v: Viewer, selector: str, value: int) -> None:
    """Move a range input as a user does with the keyboard: focus it, then arrow keys one step at a time."""
    slider = v.page.locator(selector)
    slider.focus()
    current = int(float(slider.input_value()))
    key = "ArrowRight" if value > current else "ArrowLeft"
    for _ in range(abs(value - current)):
        v.page.keyboard.press(key)
    assert int(float(slider.input_value())) == value


def distance(a: list[float], b: list[float]) -> float:
    return math.dist(a, b)


def test_the_wagon_slider_moves_the_drawn_base_and_release_brings_it_back(open_viewer: OpenViewer) -> None:
    v = open_viewer(scenario="doll_face")
    start = v.hook("basePosition")
    assert v.frame["baseM"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-4) and v.frame["baseLive"] is False
    set_slider(v, "#wagon-x", 15)  # 15 key presses: 15 SetBase commands, 1 cm apart
    v.wait_until(lambda: abs(v.frame["baseM"][0] - 0.15) < 1e-3, 8.0, "the session's base at x = 0.15 m")
    assert v.frame["baseLive"] is True
    v.wait_until(lambda: abs(v.hook("basePosition")[0] - start[0] - 0.15) < 2e-3, 5.0, "the drawn base 15 cm forward")
    moved = v.hook("basePosition")
    assert abs(moved[1] - start[1]) < 1e-3 and abs(moved[2] - start[2]) < 1e-3
    readout = v.page.locator("#hud-wagon")  # settled: 15 retargeted blends may pass 0.15 m by a few mm on the way
    v.wait_until(lambda: readout.inner_text().startswith("0.15, "), 5.0, "the HUD's wagon readout at 0.15 m")
    box = readout.bounding_box()
    assert box is not None and box["height"] < 26, f"the wagon readout wraps: {box}"  # one 13 px line is ~18 px
    assert v.page.locator("#wagon-live").is_visible()
    v.screenshot("test_the_wagon_slider_moves_the_drawn_base_and_release_brings_it_back")
    v.page.click("#wagon-release")
    v.wait_until(lambda: abs(v.frame["baseM"][0]) < 1e-3 and not v.frame["baseLive"], 8.0, "the base back at 0")
    assert abs(v.hook("basePosition")[0] - start[0]) < 5e-3


def test_the_camera_follows_the_wagon_on_a_long_ride(open_viewer: OpenViewer) -> None:
    v = open_viewer(scenario="wagon_braking")
    target0 = v.hook("camera()")["target"]
    v.wait_until(lambda: v.frame["baseM"][0] > 2.0, 20.0, "the wagon 2 m down the road")
    x = v.frame["baseM"][0]
    v.wait_until(lambda: v.hook("camera()")["target"][0] - target0[0] > x - 0.6, 3.0, "the camera came along")
    head = v.hook("screenOf(window.__neckhead.headWorldPosition())")
    size = v.page.evaluate(
        "() => [document.getElementById('view').clientWidth, document.getElementById('view').clientHeight]"
    )
    v.screenshot("test_the_camera_follows_the_wagon_on_a_long_ride")
    assert 0 < head["x"] < size[0] and 0 < head["y"] < size[1], f"the head at {head} left the {size} view"


def test_the_frame_key_points_the_camera_at_the_head_again(open_viewer: OpenViewer) -> None:
    v = open_viewer(scenario="doll_face")
    v.wait_until(lambda: v.hook("framings") == 1, 5.0, "the first framing")
    framed = v.hook("camera()")["position"]
    box = v.page.locator("#view").bounding_box()
    assert box is not None
    x0, y0 = box["x"] + 0.35 * box["width"], box["y"] + 0.3 * box["height"]
    top = v.page.evaluate(f"() => document.elementFromPoint({x0}, {y0})?.id")
    assert top == "view", f"the drag would start on #{top}"
    mouse = v.page.mouse  # orbit: drag on the canvas, away from the doll
    mouse.move(x0, y0)
    mouse.down()
    mouse.move(box["x"] + 0.6 * box["width"], box["y"] + 0.45 * box["height"], steps=10)
    mouse.up()
    orbited = v.hook("camera()")["position"]
    assert distance(orbited, framed) > 0.3, "the drag orbited the camera"
    v.page.locator("#view").focus()
    v.page.keyboard.press("f")
    v.wait_until(lambda: v.hook("framings") == 2, 5.0, "the F key framed the view again")
    again = v.hook("camera()")["position"]
    v.screenshot("test_the_frame_key_points_the_camera_at_the_head_again")
    assert distance(again, framed) < 0.08, f"framed at {framed}, orbited to {orbited}, F gave {again}"


def _luminance(hex_colour: str) -> float:
    def lin(c: float) -> float:
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (int(hex_colour[k : k + 2], 16) / 255 for k in (1, 3, 5))
    return 0.2126 * lin(r) + 0.7152 * lin(g) + 0.0722 * lin(b)


def test_muscles_at_typical_activations_are_drawn_lighter_than_the_dark_end(open_viewer: OpenViewer) -> None:
    """The activations of a calm session are a few percent: on the log scale they read as blue-teal, not as the
    map's near-black zero (#440154, luminance 0.019)."""
    v = open_viewer(scenario="doll_face")
    v.wait_until(lambda: v.frame["simTime"] > 1.0, 10.0, "a second of simulation")
    colours = v.hook("muscleColorSample()")
    v.screenshot("test_muscles_at_typical_activations_are_drawn_lighter_than_the_dark_end")
    lum = [_luminance(c) for c in colours]
    assert median(lum) > 2.0 * _luminance("#440154"), f"the muscles are drawn dark: {colours}"
    ticks = v.page.locator("#legend-ticks span").all_inner_texts()
    assert ticks[0] == "0" and ticks[-1] == "1" and ".1" in ticks, ticks
