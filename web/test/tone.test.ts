import { fromBinary } from "@bufbuild/protobuf";
import { describe, expect, it } from "vitest";
import { ClientMessageSchema } from "../src/gen/neckhead/v1/sim_pb";
import { encodeCommand } from "../src/shared/decode";
import { toneLabel } from "../src/viewer/labels";

describe("muscle tone", () => {
  it("the tone slider's command encodes as SetTone with its seq", () => {
    const m = fromBinary(ClientMessageSchema, encodeCommand(3, { case: "setTone", value: { tone: 0.75 } }));
    expect(m.seq).toBe(3n);
    expect(m.command.case).toBe("setTone");
    if (m.command.case === "setTone") expect(m.command.value.tone).toBeCloseTo(0.75, 6);
  });

  it("the readout names the tone and clamps what lies outside [0, 1]", () => {
    expect(toneLabel(0)).toBe("0.00 relaxed");
    expect(toneLabel(0.5)).toBe("0.50 firm");
    expect(toneLabel(1)).toBe("1.00 tense");
    expect(toneLabel(1.7)).toBe("1.00 tense");
    expect(toneLabel(Number.NaN)).toBe("0.00 relaxed");
  });
});
