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
