// Display names of the controllers Scene.controllers offers.
const LABELS: Record<string, string> = {
  sda: "deep SdA",
  shallow: "shallow 2006",
  state: "state",
  oracle: "oracle",
  reflex: "reflex",
};

/** "deep SdA" for "sda", …; other names as they are. */
export function controllerLabel(name: string): string {
  return LABELS[name] ?? name;
}

/** The tone slider's readout: "0.00 relaxed" … "1.00 tense" (a tone outside [0, 1] is shown clamped). */
export function toneLabel(tone: number): string {
  const t = Number.isFinite(tone) ? Math.min(1, Math.max(0, tone)) : 0;
  const word = t < 0.25 ? "relaxed" : t < 0.75 ? "firm" : "tense";
  return `${t.toFixed(2)} ${word}`;
}
