import { describe, expect, it } from "vitest";
import { VIRIDIS, toHex, viridis, viridisCss } from "../src/shared/colormap";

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
