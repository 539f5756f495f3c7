import { describe, expect, it } from "vitest";
import { facePose, NEUTRAL_FACE, weightOf } from "../src/viewer/face";
import { controllerLabel } from "../src/viewer/labels";
import { SimApi, apiPrefix } from "../src/shared/api";

const NAMES = ["neutral", "awe", "anger", "pleasure"];

describe("face from the expression weights", () => {
  it("neutral is the rest pose", () => {
    expect(facePose(NAMES, [1, 0, 0, 0])).toEqual(NEUTRAL_FACE);
  });
  it("awe raises the brows, widens the eyes and opens the mouth", () => {
    const p = facePose(NAMES, [0, 1, 0, 0]);
    expect(p.browRaise).toBeGreaterThan(0.5);
    expect(p.lidOpen).toBeGreaterThan(NEUTRAL_FACE.lidOpen);
    expect(p.mouthOpen).toBe(1);
  });
  it("anger knits the brows, narrows the eyes and frowns; pleasure smiles", () => {
    const a = facePose(NAMES, [0, 0, 1, 0]);
    expect(a.browTilt).toBeGreaterThan(0.3);
    expect(a.lidOpen).toBeLessThan(NEUTRAL_FACE.lidOpen);
    expect(a.mouthCurve).toBeLessThan(-0.5);
    expect(facePose(NAMES, [0, 0, 0, 1]).mouthCurve).toBe(1);
  });
  it("reads weights by name (the rig's order), ignoring missing names and bad values", () => {
    expect(weightOf(["pleasure", "awe"], [0.3, 0.7], "awe")).toBe(0.7);
    expect(weightOf(NAMES, [0.5], "anger")).toBe(0);
    expect(weightOf(NAMES, [0, Number.NaN], "awe")).toBe(0);
    expect(weightOf(NAMES, [0, 3], "awe")).toBe(1);
  });
});

describe("labels and URLs", () => {
  it("names the controllers", () => {
    expect(["sda", "shallow", "state", "oracle", "reflex", "http://x/m"].map(controllerLabel))
      .toEqual(["deep SdA", "shallow 2006", "state", "oracle", "reflex", "http://x/m"]);
  });
  it("builds relative API and stream URLs, with an optional ?api= prefix", () => {
    const plain = new SimApi(apiPrefix("?session=1"), "http://h:8100/?session=1");
    expect(plain.url("/v1/sessions")).toBe("http://h:8100/v1/sessions");
    expect(plain.streamUrl("a b")).toBe("ws://h:8100/v1/sessions/a%20b/stream");
    const pre = new SimApi(apiPrefix("?api=/api/sim/"), "https://stack.example/viewer/?api=/api/sim/");
    expect(pre.url("/v1/sessions")).toBe("https://stack.example/api/sim/v1/sessions");
    expect(pre.streamUrl("x")).toBe("wss://stack.example/api/sim/v1/sessions/x/stream");
  });
});
