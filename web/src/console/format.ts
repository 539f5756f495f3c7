// Small formatting helpers shared by the console's views.

export function fmtDuration(s: unknown): string {
  if (typeof s !== "number" || !Number.isFinite(s) || s < 0) return "–";
  if (s < 1) return "<1 s";
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  const h = Math.floor(s / 3600);
  return `${h} h ${Math.round((s - 3600 * h) / 60)} min`;
}

export function fmtRate(v: unknown, unit: string): string {
  if (typeof v !== "number" || !Number.isFinite(v)) return "–";
  const abs = Math.abs(v);
  const text = abs >= 1e6 ? `${(v / 1e6).toFixed(2)} M` : abs >= 1e4 ? `${(v / 1e3).toFixed(1)} k` :
    abs >= 100 ? v.toFixed(0) : v.toFixed(1);
  return `${text} ${unit}`;
}

export function fmtNumber(v: unknown, digits = 4): string {
  if (typeof v !== "number" || !Number.isFinite(v)) return "–";
  if (v !== 0 && (Math.abs(v) < 1e-3 || Math.abs(v) >= 1e5)) return v.toExponential(2);
  return Number(v.toPrecision(digits)).toString();
}

export function fmtPercent(f: number): string {
  return `${Math.floor(Math.max(0, Math.min(1, f)) * 100)} %`;
}

/** An element with attributes and children, the DOM way (no framework). */
export function h<K extends keyof HTMLElementTagNameMap>(tag: K, attrs: Record<string, string | boolean | undefined> = {},
  ...children: (Node | string | null | undefined)[]): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === false) continue;
    if (k === "class") el.className = String(v);
    else if (k === "text") el.textContent = String(v);
    else el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) {
    if (c === null || c === undefined) continue;
    el.append(typeof c === "string" ? document.createTextNode(c) : c);
  }
  return el;
}
