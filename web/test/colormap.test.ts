import { describe, expect, it } from "vitest";
import {
  ACTIVATION_KNEE,
  VIRIDIS,
  activationAt,
  activationColor,
  activationScale,
  legendTicks,
  toHex,
  viridis,
  viridisCss,
} from "../src/shared/colormap";

// relative luminance of an sRGB colour (0..1 channels)
function luminance([r, g, b]: readonly number[]): number {
  const lin = (c: number) => (c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4);
  return 0.2126 * lin(r!) + 0.7152 * lin(g!) + 0.0722 * lin(b!);
}

describe("viridis", () => {
  it("is the published 256-entry table: its ends and middle", () => {
    expect(VIRIDIS).toHaveLength(256);
    expect(toHex(viridis(0))).toBe("#440154");
    expect(toHex(viridis(1))).toBe("#fde725");
    expect(toHex(viridis(128 / 255))).toBe("#21918c");
  });

  it("rises monotonically in luminance (perceptual ordering)", () => {
    let prev = -1;
    for (let k = 0; k <= 100; k++) {
      const l = luminance(viridis(k / 100));
      expect(l).toBeGreaterThan(prev);
      prev = l;
    }
  });

  it("clamps out-of-range inputs and reads NaN as 0", () => {
    expect(viridis(-3)).toEqual(viridis(0));
    expect(viridis(7)).toEqual(viridis(1));
    expect(viridis(Number.NaN)).toEqual(viridis(0));
  });

  it("interpolates between entries", () => {
    const a = viridis(10 / 255), b = viridis(11 / 255), m = viridis(10.5 / 255);
    for (let c = 0; c < 3; c++) expect(m[c]).toBeCloseTo((a[c]! + b[c]!) / 2, 6);
  });

  it("gives the legend a CSS gradient from the first to the last colour", () => {
    const css = viridisCss(4);
    expect(css.startsWith("linear-gradient(to right, #440154 0.0%")).toBe(true);
    expect(css.endsWith("#fde725 100.0%)")).toBe(true);
  });
});

describe("the activation scale", () => {
  it("spreads the typical 0–0.1 over half the map (a linear map gave it a tenth)", () => {
    expect(activationScale(0)).toBe(0);
    expect(activationScale(1)).toBeCloseTo(1, 12);
    expect(activationScale(0.1)).toBeGreaterThan(0.45);
    expect(activationScale(0.01)).toBeGreaterThan(0.09);
  });

  it("keeps a low activation well lighter than zero (the muscles read as dark no more)", () => {
    const dark = luminance(activationColor(0));
    expect(luminance(activationColor(0.05))).toBeGreaterThan(2.5 * dark);
    expect(luminance(activationColor(0.05))).toBeGreaterThan(3 * luminance(viridis(0.05)) - 1e-9);
  });

  it("is ordered: more activation is never darker", () => {
    let prev = -1;
    for (let k = 0; k <= 200; k++) {
      const l = luminance(activationColor(k / 200));
      expect(l).toBeGreaterThanOrEqual(prev);
      prev = l;
    }
  });

  it("inverts exactly, is linear below its knee, and clamps like the map", () => {
    for (const a of [0, 0.003, 0.02, 0.1, 0.5, 1]) expect(activationAt(activationScale(a))).toBeCloseTo(a, 12);
    const slope = activationScale(ACTIVATION_KNEE / 100) / (ACTIVATION_KNEE / 100);
    expect(activationScale(ACTIVATION_KNEE / 200) / (ACTIVATION_KNEE / 200)).toBeCloseTo(slope, 1);
    expect(activationScale(-1)).toBe(0);
    expect(activationScale(3)).toBeCloseTo(1, 12);
    expect(activationScale(Number.NaN)).toBe(0);
  });

  it("labels the legend at its own positions, from 0 at the left to 1 at the right", () => {
    const ticks = legendTicks();
    expect(ticks[0]).toEqual({ label: "0", percent: 0 });
    expect(ticks.at(-1)!.label).toBe("1");
    expect(ticks.at(-1)!.percent).toBeCloseTo(100, 9);
    const tenth = ticks.find((t) => t.label === ".1")!;
    expect(tenth.percent).toBeCloseTo(activationScale(0.1) * 100, 9);
    for (let k = 1; k < ticks.length; k++) expect(ticks[k]!.percent).toBeGreaterThan(ticks[k - 1]!.percent);
  });
});
