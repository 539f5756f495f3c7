"""The viewer's wagon controls, its camera (framing, following the wagon) and its activation colours, in a real
browser against the real services (conftest.py). Asserted from the frames the page received and the drawn scene's
state, not from pixels; each test leaves a screenshot in out/e2e/<test name>.png."""

from __future__ import annotations

import math
from collections.abc import Callable
from statistics import median
from typing import Any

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


def top_element_at(v: Viewer, p: dict[str, float]) -> str | None:
    """The id of what the user sees at a canvas point (the canvas fills the page): `view` where the 3D view shows."""
    top: str | None = v.page.evaluate(f"() => document.elementFromPoint({p['x']}, {p['y']})?.id")
    return top


VIEW_NOW = """() => {
    const n = window.__neckhead, head = n.screenOf(n.headWorldPosition()), doll = n.dollScreenPosition();
    const at = (p) => document.elementFromPoint(p.x, p.y)?.id ?? null;
    return { marker: n.targetMarker.shown, markerDrawn: !document.getElementById("target-marker").hidden,
             head, doll, atHead: at(head), atDoll: at(doll) };
}"""
"""What the view shows at one instant (one task in the page, so the doll cannot move between the reads)."""


def test_the_camera_follows_the_wagon_on_a_long_ride(open_viewer: OpenViewer) -> None:
    """The camera catches up with the wagon and rides with it: the head stays in view, and so does the doll (the
    wagon carries it) but for moments when its circle takes it under a panel, which the edge marker then says."""
    v = open_viewer(scenario="wagon_braking")
    target0 = v.hook("camera()")["target"]
    v.wait_until(lambda: v.frame["baseM"][0] > 2.0, 20.0, "the wagon 2 m down the road")
    x = v.frame["baseM"][0]
    v.wait_until(lambda: v.hook("camera()")["target"][0] - target0[0] > x - 0.6, 3.0, "the camera came along")
    v.wait_until(lambda: v.hook("follow")["offsetM"] < 0.01, 5.0, "the camera caught up with the wagon")
    seen: list[dict[str, Any]] = []

    def doll_shown() -> bool:
        seen.append(v.page.evaluate(VIEW_NOW))
        return not seen[-1]["marker"]

    v.wait_until(doll_shown, 10.0, "the doll shown (no marker)")
    v.screenshot("test_the_camera_follows_the_wagon_on_a_long_ride")
    for now in seen:
        assert now["atHead"] == "view", f"the head at {now['head']} is out of view or under a panel"
        assert now["marker"] == now["markerDrawn"], now
        if not now["marker"]:
            assert now["atDoll"] == "view", f"no marker, but the doll is not to be seen: {now}"
        if now["atDoll"] != "view":
            assert now["marker"], f"the doll is not to be seen, and no marker says so: {now}"


def test_the_edge_marker_points_at_the_doll_out_of_view_and_goes_when_it_shows(open_viewer: OpenViewer) -> None:
    """Pan the view (right-button drag) until the doll is off the canvas: a marker at the edge of the view's clear
    middle points at it and says how far it is from the head; clicking it frames head and doll again, and it goes."""
    v = open_viewer(scenario="doll_face")  # the doll held calmly 1 m ahead at eye level
    v.wait_until(lambda: v.hook("framings") == 1 and v.frame["simTime"] > 1.0, 10.0, "framed, a second in")
    assert top_element_at(v, v.hook("dollScreenPosition()")) == "view"
    assert not v.hook("targetMarker")["shown"] and not v.page.locator("#target-marker").is_visible()
    box = v.page.locator("#view").bounding_box()
    assert box is not None
    mouse = v.page.mouse
    mouse.move(box["x"] + 0.6 * box["width"], box["y"] + 0.35 * box["height"])
    mouse.down(button="right")
    mouse.move(box["x"] + 0.05 * box["width"], box["y"] + 0.35 * box["height"], steps=12)
    mouse.up(button="right")
    v.wait_until(lambda: v.hook("targetMarker")["shown"], 5.0, "the marker shown")
    doll = v.hook("dollScreenPosition()")
    assert doll["x"] < 0 or top_element_at(v, doll) != "view", f"the pan left the doll in view at {doll}"
    m = v.hook("targetMarker")
    v.screenshot("test_the_edge_marker_points_at_the_doll_out_of_view_and_goes_when_it_shows")
    el = v.page.locator("#target-marker")
    assert el.is_visible()
    assert top_element_at(v, m) in ("target-marker", "target-marker-label", "target-marker-arrow"), "under a panel"
    towards = math.degrees(math.atan2(doll["y"] - m["y"], doll["x"] - m["x"]))
    assert abs((towards - m["angleDeg"] + 180) % 360 - 180) < 15, (
        f"the arrow points {m['angleDeg']:.0f}°, the doll is {towards:.0f}°"
    )
    head_to_doll = distance(v.hook("headWorldPosition()"), v.hook("dollWorldPosition()"))
    shown_m = float(el.inner_text().split()[1])
    assert abs(shown_m - head_to_doll) < 0.1, (
        f"the marker says {el.inner_text()!r}, the doll is {head_to_doll:.2f} m away"
    )
    el.click()
    v.wait_until(lambda: v.hook("framings") == 2, 5.0, "the marker's click framed the view again")
    v.wait_until(lambda: not v.hook("targetMarker")["shown"], 5.0, "the marker gone")
    assert top_element_at(v, v.hook("dollScreenPosition()")) == "view"
    assert not el.is_visible()


def test_setbase_after_a_long_ride_says_the_wagon_drives_back(open_viewer: OpenViewer) -> None:
    """Three metres down wagon_braking's road a touch of the wagon slider sends the wagon back to within ±0.3 m of
    the start: the viewer says so (how far, about how long), and the camera rides back with it."""
    v = open_viewer(scenario="wagon_braking")
    v.wait_until(lambda: v.frame["baseM"][0] > 3.0, 25.0, "the wagon 3 m down the road")
    slider = v.page.locator("#wagon-x")
    slider.focus()
    v.page.keyboard.press("ArrowLeft")
    v.wait_until(
        lambda: any("drives" in n["message"] for n in v.hook("notices")), 3.0, "a notice that the wagon drives back"
    )
    notice = next(n["message"] for n in v.hook("notices") if "drives" in n["message"])
    assert " m back" in notice and "about" in notice, notice
    assert v.page.locator(".toast", has_text="drives").is_visible()
    v.screenshot("test_setbase_after_a_long_ride_says_the_wagon_drives_back")
    v.wait_until(lambda: abs(v.frame["baseM"][0]) < 0.35 and v.frame["baseLive"], 15.0, "the wagon back by the start")
    v.wait_until(lambda: v.hook("follow")["offsetM"] < 0.01, 5.0, "the camera rode back with it")
    head = v.hook("screenOf(window.__neckhead.headWorldPosition())")
    assert top_element_at(v, head) == "view", f"the head at {head} is out of view"
    # the scenario's doll rides on down the road (it is the scenario's, not the wagon's): the marker says where
    v.wait_until(lambda: v.hook("targetMarker")["shown"], 10.0, "the marker for the doll that rode on")
    away = float(v.hook("targetMarker")["label"].split()[1])
    assert away > 1.6, f"the doll is {away} m from the head"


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
