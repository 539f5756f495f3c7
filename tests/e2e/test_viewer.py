"""The viewer in a real browser against the real services (see conftest.py): one behaviour per test, each with a
screenshot in out/e2e/<test name>.png."""

from __future__ import annotations

import base64
import io
import itertools
import json
import math
import time
from collections.abc import Callable
from statistics import fmean

import pytest
from e2e_support import VIEWPORT, Inference, Sim, Viewer

pytestmark = pytest.mark.e2e

OpenViewer = Callable[..., Viewer]


def set_slider(v: Viewer, selector: str, value: int) -> None:
    """Move a range input the way a user does with the keyboard: focus it, then arrow keys one step at a time."""
    slider = v.page.locator(selector)
    slider.focus()
    current = int(float(slider.input_value()))
    key = "ArrowRight" if value > current else "ArrowLeft"
    for _ in range(abs(value - current)):
        v.page.keyboard.press(key)
    assert int(float(slider.input_value())) == value


def hud_number(v: Viewer, element_id: str) -> float:
    text = v.page.locator(f"#{element_id}").inner_text()
    return float(text.rstrip("°").strip())


def quat_angle_deg(q: list[float]) -> float:
    return math.degrees(2.0 * math.acos(min(1.0, abs(q[0]))))


def test_viewer_gets_a_webgl_context_and_draws_the_character(open_viewer: OpenViewer) -> None:
    from PIL import Image, ImageStat

    v = open_viewer()
    webgl = v.hook("webgl")
    assert webgl["version"] == 2, webgl
    assert webgl["renderer"], webgl
    # the context the viewer draws with really is WebGL2 (not a claim of the hook): ask the canvas itself
    assert v.page.evaluate(
        "() => { const c = document.getElementById('view'); "
        "return c.getContext('webgl2') instanceof WebGL2RenderingContext; }"
    )
    scene = v.hook("scene")
    assert scene["muscles"] == 72 and scene["muscleObjects"] == 72
    assert scene["skull"] is True
    assert {"thorax", "skull", "c1", "c2", "c3", "c4", "c5", "c6", "c7"} <= set(scene["bodies"])
    v.wait_until(lambda: v.hook("renders") > 3, 10.0, "the view drawn a few times")
    png = base64.b64decode(v.hook("canvasSnapshot()").split(",", 1)[1])
    img = Image.open(io.BytesIO(png)).convert("RGBA")
    white = Image.new("RGBA", img.size, (255, 255, 255, 255))
    grey = Image.alpha_composite(white, img).convert("L")
    stddev = ImageStat.Stat(grey).stddev[0]
    drawn = 1.0 - img.getchannel("A").histogram()[0] / (img.width * img.height)
    v.screenshot("test_viewer_gets_a_webgl_context_and_draws_the_character")
    assert stddev > 12.0, f"the canvas looks blank (luminance stddev {stddev:.1f})"
    assert drawn > 0.05, f"only {drawn:.1%} of the canvas is drawn"


def test_frames_arrive_in_the_browser_as_a_live_stream(open_viewer: OpenViewer) -> None:
    """Frames received by the page over 5 s of the stream's 60 Hz. The speed target itself (>= 55 frames/s
    delivered) is `neckhead bench stream`'s, where the machine's load is recorded. A fixed rate here (it was
    >= 40/s) is load-sensitive: a busy 2-core machine can fall under it with nothing wrong with the stream (the
    session, the browser's software WebGL and other jobs share the cores; latest-frame-wins drops frames a slow
    page does not read in time). What this checks instead cannot pass for a stalled or trickling stream: frames
    arrive in every half second of the window (no half-second gap), the page receives at least half of what the
    session published (its `seq`), and the session publishes at least a quarter of the 60 Hz. Against the nominal
    rate alone it failed in a CI check where the session, short of CPU, ran at 0.56x real time and published
    28.4 frames/s, of which the page received 25.5/s: the stream was fine."""
    # frames received, not drawn: software WebGL says nothing of a user's frame rate, and drawing at full rate
    # would take the CPU the session needs on this 2-core machine, so the page draws 4 times a second meanwhile
    v = open_viewer(fps="4")
    hz, window_s, slot_s = 60.0, 5.0, 0.5
    n0, seq0, t0 = v.hook("framesReceived"), v.frame["seq"], time.monotonic()
    counts = [n0]
    while time.monotonic() - t0 < window_s:
        time.sleep(slot_s)
        counts.append(v.hook("framesReceived"))
    n1, seq1, t1 = counts[-1], v.frame["seq"], time.monotonic()
    per_slot = [b - a for a, b in itertools.pairwise(counts)]
    v.screenshot("test_frames_arrive_in_the_browser_as_a_live_stream")
    # the diagnosis when it fails: frames the session published (seq) vs received, and the real-time factor
    why = (
        f"{n1 - n0} frames received in {t1 - t0:.1f} s ({(n1 - n0) / (t1 - t0):.1f}/s; per {slot_s} s: {per_slot}); "
        f"the session published {(seq1 - seq0) / (t1 - t0):.1f}/s (seq), real-time factor "
        f"{v.frame['realtimeFactor']:.2f}"
    )
    assert min(per_slot) > 0, f"the stream stalled: {why}"
    assert n1 - n0 >= 0.5 * (seq1 - seq0), f"the page lost most of what was published: {why}"
    assert seq1 - seq0 >= 0.25 * hz * (t1 - t0), f"the session trickled: {why}"


def _point_at_azimuth(v: Viewer, degrees_left: float) -> list[float]:
    """A point in the drag plane (camera-facing, through the doll) seen from the eyes `degrees_left` further left
    than the doll, at the doll's height."""
    eyes, doll, cam = v.hook("eyesWorldPosition()"), v.hook("dollWorldPosition()"), v.hook("camera()")
    c = cam["direction"]
    az = math.atan2(doll[1] - eyes[1], doll[0] - eyes[0]) + math.radians(degrees_left)
    u = [math.cos(az), math.sin(az), 0.0]
    base = [eyes[0], eyes[1], doll[2]]
    r = sum(c[k] * (doll[k] - base[k]) for k in range(3)) / sum(c[k] * u[k] for k in range(3))
    assert r > 0.2, f"the drag plane cannot reach {degrees_left}° left (r = {r:.2f} m)"
    return [base[k] + r * u[k] for k in range(3)]


def test_dragging_the_doll_left_turns_the_head_left(open_viewer: OpenViewer) -> None:
    v = open_viewer(scenario="doll_face")  # the doll held calmly straight ahead at eye level
    v.wait_until(lambda: abs(v.frame["headYawDeg"]) < 5.0 and v.frame["simTime"] > 1.0, 10.0, "the head settled ahead")
    yaw0 = v.frame["headYawDeg"]
    start = v.hook("dollScreenPosition()")
    goal = v.hook(f"screenOf({json.dumps(_point_at_azimuth(v, 30.0))})")
    top = v.page.evaluate(f"() => document.elementFromPoint({start['x']}, {start['y']})?.id")
    assert top == "view", f"the doll is under #{top}"
    mouse = v.page.mouse
    mouse.move(start["x"], start["y"])
    mouse.down()
    mouse.move(goal["x"], goal["y"], steps=12)
    mouse.up()
    released = time.monotonic()
    target = v.hook("lastFrame").get("targetM")
    took = v.wait_until(lambda: v.frame["headYawDeg"] - yaw0 >= 20.0, 5.0, "the head turned 20° left")
    elapsed = time.monotonic() - released
    v.screenshot("test_dragging_the_doll_left_turns_the_head_left")
    eyes = v.hook("eyesWorldPosition()")
    doll = v.hook("lastFrame")["targetM"]
    azimuth = math.degrees(math.atan2(doll[1] - eyes[1], doll[0] - eyes[0]))
    assert azimuth > 20.0, f"the doll went to {azimuth:.1f}° (target {target})"
    assert elapsed <= 1.5, f"the head took {elapsed:.2f} s (polling {took:.2f} s) to turn 20° left"


def test_shoulder_roll_slider_tilts_the_drawn_base(open_viewer: OpenViewer) -> None:
    v = open_viewer()
    assert quat_angle_deg(v.hook("baseQuat")) < 1.0
    set_slider(v, "#roll", 20)
    v.wait_until(lambda: abs(v.frame["shoulderRollDeg"] - 20.0) < 0.5, 5.0, "the session's roll at 20°")
    v.wait_until(lambda: abs(quat_angle_deg(v.hook("baseQuat")) - 20.0) < 1.5, 5.0, "the drawn base tilted 20°")
    q = v.hook("baseQuat")
    v.screenshot("test_shoulder_roll_slider_tilts_the_drawn_base")
    axis = [c / math.sin(math.radians(quat_angle_deg(q)) / 2) for c in q[1:]]
    assert abs(axis[0]) > 0.95, f"roll turns about the forward (x) axis, got axis {axis}"
    assert axis[0] * math.copysign(1.0, q[0]) > 0, "roll raises the left shoulder (+y up): a positive turn about +x"


def _mean_hud_head_error(v: Viewer, seconds: float) -> float:
    samples = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        samples.append(hud_number(v, "hud-head-error"))
        time.sleep(0.1)
    return fmean(samples)


def test_shallow_controller_with_tilted_shoulders_grows_head_error(open_viewer: OpenViewer) -> None:
    v = open_viewer(controller="sda")
    set_slider(v, "#pitch", 20)
    v.wait_until(lambda: abs(v.frame["shoulderPitchDeg"] - 20.0) < 0.5, 5.0, "the shoulders pitched 20°")
    time.sleep(2.0)
    assert v.frame["controller"]["active"] != "reflex"
    deep = _mean_hud_head_error(v, 3.0)
    v.page.select_option("#controller", "shallow")
    v.wait_until(lambda: "shallow" in v.frame["controller"]["requested"], 5.0, "the shallow controller requested")
    time.sleep(2.0)
    shallow = _mean_hud_head_error(v, 3.0)
    v.screenshot("test_shallow_controller_with_tilted_shoulders_grows_head_error")
    assert v.page.locator("#hud-controller").inner_text() == "shallow 2006"
    assert shallow > deep + 1.0, f"head error: deep {deep:.1f}°, shallow {shallow:.1f}°"


def test_muscle_colours_follow_activations(open_viewer: OpenViewer) -> None:
    v = open_viewer()
    time.sleep(1.0)
    before = v.hook("muscleColorSample()")
    assert len(before) >= 8 and all(c.startswith("#") and len(c) == 7 for c in before)
    set_slider(v, "#roll", 25)
    v.wait_until(lambda: v.hook("muscleColorSample()") != before, 5.0, "the sampled muscle colours changed")
    v.screenshot("test_muscle_colours_follow_activations")
    after = v.hook("muscleColorSample()")
    assert sum(a != b for a, b in zip(before, after, strict=True)) >= 2, (before, after)


def test_bad_command_shows_a_notice_and_session_continues(open_viewer: OpenViewer) -> None:
    v = open_viewer()
    bad = json.dumps({"name": "bad", "duration_s": -5.0, "target": {"keys": [[0.0, 1.0, 0.0, 0.17]]}})
    v.page.set_input_files(
        "#scenario-file", files=[{"name": "bad.json", "mimeType": "application/json", "buffer": bad.encode()}]
    )
    v.wait_until(lambda: any(n["kind"] == "error" for n in v.hook("notices")), 5.0, "an Error notice")
    notice = next(n for n in v.hook("notices") if n["kind"] == "error")
    assert notice["field"].startswith("play_scenario.json"), notice
    toast = v.page.locator(".toast.error").first
    toast.wait_for(state="visible", timeout=2000)
    assert notice["field"] in toast.inner_text()
    box = toast.bounding_box()
    assert box is not None and box["y"] > VIEWPORT["height"] / 2, f"the toast covers the head: {box}"
    for panel in (".hud", ".charts", ".controls"):  # it sits between the panels, over the floor
        other = v.page.locator(panel).bounding_box()
        assert other is not None
        apart = box["x"] >= other["x"] + other["width"] or box["x"] + box["width"] <= other["x"]
        assert apart or box["y"] >= other["y"] + other["height"], f"the toast overlaps {panel}: {box} {other}"
    v.screenshot("test_bad_command_shows_a_notice_and_session_continues")
    n0 = v.hook("framesReceived")
    time.sleep(2.0)
    assert v.hook("framesReceived") - n0 > 40, "frames stopped after the refused command"
    assert v.hook("connected") is True


def test_inference_api_loss_shows_fallback_and_recovers(open_viewer: OpenViewer, inference: Inference) -> None:
    v = open_viewer(controller="sda")
    badge = v.page.locator("#fallback-badge")
    v.wait_until(lambda: not v.frame["controller"]["fallback"], 10.0, "the deep controller running")
    assert badge.is_hidden()
    inference.kill()
    try:
        badge.wait_for(state="visible", timeout=10_000)
        assert v.frame["controller"]["fallback"] is True
        assert v.frame["controller"]["active"] == "reflex"
        assert v.page.locator("#fallback-reason").inner_text().strip(), "the badge gives the reason"
        v.screenshot("test_inference_api_loss_shows_fallback_and_recovers")
    finally:
        inference.start()
    badge.wait_for(state="hidden", timeout=20_000)
    assert v.frame["controller"]["fallback"] is False
    assert v.frame["controller"]["active"] != "reflex"


def test_two_tabs_drive_two_sessions(open_viewer: OpenViewer, sim: Sim) -> None:
    a = open_viewer()
    b = open_viewer()
    assert a.hook("sessionId") != b.hook("sessionId")
    listed = {s["id"] for s in sim.sessions()}
    assert {a.hook("sessionId"), b.hook("sessionId")} <= listed
    set_slider(a, "#roll", 15)
    set_slider(b, "#pitch", -10)
    a.wait_until(lambda: abs(a.frame["shoulderRollDeg"] - 15.0) < 0.5, 5.0, "tab A's roll at 15°")
    b.wait_until(lambda: abs(b.frame["shoulderPitchDeg"] + 10.0) < 0.5, 5.0, "tab B's pitch at -10°")
    assert abs(a.frame["shoulderPitchDeg"]) < 0.5 and abs(b.frame["shoulderRollDeg"]) < 0.5
    na, nb = a.hook("framesReceived"), b.hook("framesReceived")
    time.sleep(1.5)
    assert a.hook("framesReceived") - na > 5 and b.hook("framesReceived") - nb > 5, "both tabs receive frames"
    a.screenshot("test_two_tabs_drive_two_sessions")
    b.screenshot("test_two_tabs_drive_two_sessions-tab-b")
