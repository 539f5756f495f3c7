// Viridis (van der Walt & Smith, matplotlib's default; CC0): the published 256-entry table, as 8-bit sRGB.
// A perceptually uniform map whose lightness rises monotonically from 0 (dark purple) to 1 (yellow).
const VIRIDIS_HEX =
  "44015444025645045745055946075a46085c460a5d460b5e470d60470e61471063471164471365481467481668481769" +
  "48186a481a6c481b6d481c6e481d6f481f70482071482173482374482475482576482677482878482979472a7a472c7a" +
  "472d7b472e7c472f7d46307e46327e46337f463480453581453781453882443983443a83443b84433d84433e85423f85" +
  "4240864241864142874144874045884046883f47883f48893e49893e4a893e4c8a3d4d8a3d4e8a3c4f8a3c508b3b518b" +
  "3b528b3a538b3a548c39558c39568c38588c38598c375a8c375b8d365c8d365d8d355e8d355f8d34608d34618d33628d" +
  "33638d32648e32658e31668e31678e31688e30698e306a8e2f6b8e2f6c8e2e6d8e2e6e8e2e6f8e2d708e2d718e2c718e" +
  "2c728e2c738e2b748e2b758e2a768e2a778e2a788e29798e297a8e297b8e287c8e287d8e277e8e277f8e27808e26818e" +
  "26828e26828e25838e25848e25858e24868e24878e23888e23898e238a8d228b8d228c8d228d8d218e8d218f8d21908d" +
  "21918c20928c20928c20938c1f948c1f958b1f968b1f978b1f988b1f998a1f9a8a1e9b8a1e9c891e9d891f9e891f9f88" +
  "1fa0881fa1881fa1871fa28720a38620a48621a58521a68522a78522a88423a98324aa8325ab8225ac8226ad8127ad81" +
  "28ae8029af7f2ab07f2cb17e2db27d2eb37c2fb47c31b57b32b67a34b67935b77937b87838b9773aba763bbb753dbc74" +
  "3fbc7340bd7242be7144bf7046c06f48c16e4ac16d4cc26c4ec36b50c46a52c56954c56856c66758c7655ac8645cc863" +
  "5ec96260ca6063cb5f65cb5e67cc5c69cd5b6ccd5a6ece5870cf5773d05675d05477d1537ad1517cd2507fd34e81d34d" +
  "84d44b86d54989d5488bd6468ed64590d74393d74195d84098d83e9bd93c9dd93ba0da39a2da37a5db36a8db34aadc32" +
  "addc30b0dd2fb2dd2db5de2bb8de29bade28bddf26c0df25c2df23c5e021c8e020cae11fcde11dd0e11cd2e21bd5e21a" +
  "d8e219dae319dde318dfe318e2e418e5e419e7e419eae51aece51befe51cf1e51df4e61ef6e620f8e621fbe723fde725";

/** The table: 256 [r, g, b] entries, each 0..255 (sRGB). */
export const VIRIDIS: ReadonlyArray<readonly [number, number, number]> = Array.from({ length: 256 }, (_, i) => {
  const h = VIRIDIS_HEX.slice(i * 6, i * 6 + 6);
  return [parseInt(h.slice(0, 2), 16), parseInt(h.slice(2, 4), 16), parseInt(h.slice(4, 6), 16)] as const;
});

/** The colour of t in [0, 1] (clamped; NaN reads as 0), linearly interpolated between table entries: sRGB 0..1. */
export function viridis(t: number): [number, number, number] {
  const x = Number.isFinite(t) ? Math.min(1, Math.max(0, t)) * 255 : 0;
  const i = Math.min(254, Math.floor(x));
  const f = x - i;
  const a = VIRIDIS[i]!, b = VIRIDIS[i + 1]!;
  return [(a[0] + (b[0] - a[0]) * f) / 255, (a[1] + (b[1] - a[1]) * f) / 255, (a[2] + (b[2] - a[2]) * f) / 255];
}

/** "#rrggbb" of an sRGB colour with channels in 0..1. */
export function toHex(rgb: readonly [number, number, number]): string {
  return "#" + rgb.map((c) => Math.round(Math.min(1, Math.max(0, c)) * 255).toString(16).padStart(2, "0")).join("");
}

/** A CSS linear-gradient of the map (for the legend), left = 0, right = 1. */
export function viridisCss(stops = 16): string {
  const parts = Array.from({ length: stops + 1 }, (_, k) => `${toHex(viridis(k / stops))} ${((k / stops) * 100).toFixed(1)}%`);
  return `linear-gradient(to right, ${parts.join(", ")})`;
}

// --- activation → colour ---------------------------------------------------------------------------------------
// Typical activations are 0.0–0.1 (holding the head up takes a few percent of each muscle): on a linear scale they
// all sit in viridis' darkest tenth. The viewer colours activation on a log scale instead, linear near zero and
// logarithmic above ACTIVATION_KNEE: t = ln(1 + a/k) / ln(1 + 1/k). With k = 0.02, a = 0.01 → 0.10, 0.05 → 0.32,
// 0.1 → 0.46, 0.5 → 0.82, 1 → 1, so the 0.0–0.1 range spans half the map (purple → teal) and stays ordered.

/** Where the activation scale turns from linear to logarithmic. */
export const ACTIVATION_KNEE = 0.02;
const LOG_SPAN = Math.log1p(1 / ACTIVATION_KNEE);

/** The position in [0, 1] on the colour map of an activation (clamped to [0, 1]; NaN reads as 0). */
export function activationScale(a: number): number {
  const x = Number.isFinite(a) ? Math.min(1, Math.max(0, a)) : 0;
  return Math.log1p(x / ACTIVATION_KNEE) / LOG_SPAN;
}

/** The activation at a position t in [0, 1] of the map (the inverse of `activationScale`). */
export function activationAt(t: number): number {
  const x = Math.min(1, Math.max(0, t));
  return ACTIVATION_KNEE * Math.expm1(x * LOG_SPAN);
}

/** The colour of an activation: viridis on the log scale (sRGB 0..1). */
export function activationColor(a: number): [number, number, number] {
  return viridis(activationScale(a));
}

/** The legend's tick labels (activations) and where they sit on the bar (0..100 %). */
export const LEGEND_ACTIVATIONS: readonly number[] = [0, 0.01, 0.05, 0.1, 0.25, 0.5, 1];
export function legendTicks(values: readonly number[] = LEGEND_ACTIVATIONS): { label: string; percent: number }[] {
  return values.map((a) => ({ label: a === 0 || a === 1 ? String(a) : String(a).replace(/^0\./, "."), percent: activationScale(a) * 100 }));
}
