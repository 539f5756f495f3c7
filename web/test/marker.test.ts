import { describe, expect, it } from "vitest";
import { type Rect, edgeMarker, isShown, markerLabel } from "../src/viewer/marker";

// the viewer at 1280×800: the HUD top left, the controls on the right, the charts bottom left
const CANVAS: Rect = { left: 0, top: 0, right: 1280, bottom: 800 };
const HUD: Rect = { left: 12, top: 12, right: 246, bottom: 240 };
const CONTROLS: Rect = { left: 1016, top: 12, right: 1270, bottom: 790 };
const CHARTS: Rect = { left: 12, top: 606, right: 534, bottom: 790 };
const PANELS = [HUD, CONTROLS, CHARTS];
const CLEAR: Rect = { left: HUD.right + 8, top: 12, right: CONTROLS.left - 8, bottom: CHARTS.top - 8 };
const HALF = { x: 56, y: 14 };
const centre = { x: (CLEAR.left + CLEAR.right) / 2, y: (CLEAR.top + CLEAR.bottom) / 2 };

const marker = (x: number, y: number, behind = false) => edgeMarker({ x, y, behind }, CANVAS, PANELS, CLEAR, HALF);

describe("the gaze target's edge marker", () => {
  it("is not there while the doll shows, in the middle or beside a panel", () => {
    expect(marker(640, 300)).toBeNull();
    expect(marker(100, 400)).toBeNull(); // left, between the HUD and the charts: on the canvas, under no panel
  });

  it("points right from the right edge of the clear middle at a doll off the right of the view", () => {
    const m = marker(1600, centre.y)!;
    expect(m.x).toBeCloseTo(CLEAR.right - HALF.x, 6);
    expect(m.y).toBeCloseTo(centre.y, 6);
    expect(m.angleRad).toBeCloseTo(0, 6);
  });

  it("shows for a doll under a panel, on the line from the view's middle towards it", () => {
    expect(isShown({ x: 100, y: 100, behind: false }, CANVAS, PANELS)).toBe(false);
    const m = marker(100, 100)!;
    const towards = Math.atan2(100 - m.y, 100 - m.x);
    expect(Math.abs(towards - m.angleRad)).toBeLessThan(1e-9); // its arrow points at the doll
    expect(m.x).toBeGreaterThanOrEqual(CLEAR.left + HALF.x - 1e-9);
    expect(m.y).toBeGreaterThanOrEqual(CLEAR.top + HALF.y - 1e-9);
  });

  it("points to the side a doll behind the camera is on, and down for one straight behind", () => {
    const m = marker(centre.x - 30, centre.y, true)!; // behind, a little to the left
    expect(m.x).toBeCloseTo(CLEAR.left + HALF.x, 6);
    expect(Math.abs(m.angleRad)).toBeCloseTo(Math.PI, 6);
    const behind = marker(centre.x, centre.y, true)!;
    expect(behind.angleRad).toBeCloseTo(Math.PI / 2, 6);
    expect(behind.y).toBeCloseTo(CLEAR.bottom - HALF.y, 6);
  });

  it("stays inside the clear middle, off every panel, whichever way the doll is", () => {
    for (let deg = 0; deg < 360; deg += 5) {
      for (const r of [1000, 5000, 1e7]) { // all off the canvas
        const a = (deg * Math.PI) / 180;
        const m = marker(centre.x + r * Math.cos(a), centre.y + r * Math.sin(a))!;
        expect(m).not.toBeNull();
        expect(m.x - HALF.x).toBeGreaterThanOrEqual(CLEAR.left - 1e-6);
        expect(m.x + HALF.x).toBeLessThanOrEqual(CLEAR.right + 1e-6);
        expect(m.y - HALF.y).toBeGreaterThanOrEqual(CLEAR.top - 1e-6);
        expect(m.y + HALF.y).toBeLessThanOrEqual(CLEAR.bottom + 1e-6);
        expect(Math.abs(Math.atan2(Math.sin(m.angleRad - a), Math.cos(m.angleRad - a)))).toBeLessThan(1e-6);
      }
    }
  });

  it("counts a doll within a few pixels of the canvas's edge as not shown", () => {
    expect(isShown({ x: 640, y: 3, behind: false }, CANVAS, PANELS)).toBe(false);
    expect(isShown({ x: 640, y: 400, behind: true }, CANVAS, PANELS)).toBe(false);
  });

  it("says how far the doll is from the head", () => {
    expect(markerLabel(3.24)).toBe("doll 3.2 m");
    expect(markerLabel(Number.NaN)).toBe("doll");
  });
});
