// The gaze target's edge marker as pure geometry: whether the doll shows on the canvas, and if not, where on the
// edge of the view's clear middle an arrow pointing at it goes. Screen coordinates are CSS pixels, y down.

/** A screen rectangle (CSS pixels, origin top-left). */
export interface Rect {
  left: number;
  top: number;
  right: number;
  bottom: number;
}

/** A point on the screen; `behind`: it is behind the camera (x, y then its mirror through the camera plane, which
 * lies on the side the point is on). */
export interface ScreenPoint {
  x: number;
  y: number;
  behind: boolean;
}

/** Where the marker goes (its centre) and the way its arrow points (radians, screen axes: 0 right, π/2 down). */
export interface EdgeMarker {
  x: number;
  y: number;
  angleRad: number;
}

/** How far inside the canvas's edge a point must be to count as shown (the doll is about this big). */
export const SHOWN_MARGIN_PX = 8;

function inside(p: { x: number; y: number }, r: Rect, margin = 0): boolean {
  return p.x >= r.left + margin && p.x <= r.right - margin && p.y >= r.top + margin && p.y <= r.bottom - margin;
}

/** Whether the point shows: in front of the camera, on the canvas, and under none of the panels over it. */
export function isShown(p: ScreenPoint, canvas: Rect, panels: readonly Rect[]): boolean {
  return !p.behind && inside(p, canvas, SHOWN_MARGIN_PX) && !panels.some((r) => inside(p, r));
}

/**
 * The marker for a point that does not show, or null when it does. The marker sits where the line from the clear
 * rectangle's centre towards the point meets that rectangle (shrunk by the marker's half size `half`, so all of the
 * marker stays inside it and off the panels), its arrow along that line: a doll off to the right is pointed at from
 * the right edge, one behind the camera from the side it is on (straight behind: from the bottom edge).
 */
export function edgeMarker(
  p: ScreenPoint,
  canvas: Rect,
  panels: readonly Rect[],
  clear: Rect,
  half: { x: number; y: number },
): EdgeMarker | null {
  if (isShown(p, canvas, panels)) return null;
  const cx = (clear.left + clear.right) / 2, cy = (clear.top + clear.bottom) / 2;
  let dx = p.x - cx, dy = p.y - cy;
  if (!Number.isFinite(dx) || !Number.isFinite(dy) || Math.hypot(dx, dy) < 1e-6) [dx, dy] = [0, 1];
  const hx = Math.max(0, (clear.right - clear.left) / 2 - half.x);
  const hy = Math.max(0, (clear.bottom - clear.top) / 2 - half.y);
  const t = Math.min(dx === 0 ? Infinity : hx / Math.abs(dx), dy === 0 ? Infinity : hy / Math.abs(dy));
  return { x: cx + t * dx, y: cy + t * dy, angleRad: Math.atan2(dy, dx) };
}

/** The marker's text: "doll 3.2 m" (its distance from the head). */
export function markerLabel(distanceM: number): string {
  return Number.isFinite(distanceM) ? `doll ${distanceM.toFixed(1)} m` : "doll";
}
