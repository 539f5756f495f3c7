// The scenario library's own paths (services/neckhead/simulation/scenarios/*.json) for the viewer's unit tests:
// the wagon's base and the carried doll, sampled as the frames would carry them.
import { readFileSync } from "node:fs";
import { resolve } from "node:path";

const LIBRARY = resolve(import.meta.dirname, "../../services/neckhead/simulation/scenarios");

export interface LibraryScenario {
  durationS: number;
  /** [t, x, y, z] keys of the base's translation and of the doll (world, metres). */
  base: number[][];
  target: number[][];
}

export function libraryScenario(name: string): LibraryScenario {
  const s = JSON.parse(readFileSync(resolve(LIBRARY, `${name}.json`), "utf8"));
  return { durationS: s.duration_s, base: s.base?.keys ?? [[0, 0, 0, 0]], target: s.target.keys };
}

/** The keys' value at t (linear between keys, held past either end), as the scenario plays them. */
export function at(keys: readonly number[][], t: number): [number, number, number] {
  let k = 0, hi = keys.length - 1; // the last key at or before t
  while (k < hi) {
    const mid = Math.ceil((k + hi) / 2);
    if (keys[mid]![0]! <= t) k = mid;
    else hi = mid - 1;
  }
  const a = keys[k]!, b = keys[Math.min(k + 1, keys.length - 1)]!;
  const span = b[0]! - a[0]!;
  const u = span > 0 ? Math.min(1, Math.max(0, (t - a[0]!) / span)) : 0;
  return [0, 1, 2].map((i) => a[i + 1]! + u * (b[i + 1]! - a[i + 1]!)) as [number, number, number];
}

/** Frame times from 0 to durationS at `hz` (sim time). */
export function frameTimes(durationS: number, hz: number): number[] {
  const n = Math.floor(durationS * hz + 1e-9);
  return Array.from({ length: n + 1 }, (_, k) => k / hz);
}
