// Forms: client-side checks first, then the server's problem+json shown next to the field it names.
import { fieldFor, ProblemError } from "./api";

export type Errors = Record<string, string>;

export class FormView {
  readonly fields: string[];
  private readonly formError: HTMLElement;

  constructor(readonly form: HTMLFormElement) {
    this.fields = [...form.querySelectorAll<HTMLElement>(".field[data-field]")].map((el) => el.dataset.field!);
    this.formError = form.querySelector(".form-error")!;
  }

  value(name: string): string {
    const el = this.form.elements.namedItem(name) as HTMLInputElement | HTMLSelectElement | HTMLTextAreaElement | null;
    return el ? el.value.trim() : "";
  }

  input(name: string): HTMLElement | null {
    return this.form.elements.namedItem(name) as HTMLElement | null;
  }

  clear(): void {
    for (const f of this.form.querySelectorAll<HTMLElement>(".field")) {
      const msg = f.querySelector<HTMLElement>(".field-error");
      if (msg) { msg.hidden = true; msg.textContent = ""; }
      f.querySelector("input, select, textarea")?.removeAttribute("aria-invalid");
    }
    this.formError.hidden = true;
    this.formError.textContent = "";
  }

  show(errors: Errors): void {
    for (const [name, text] of Object.entries(errors)) this.showOne(name, text);
  }

  showOne(name: string | null, text: string): void {
    const field = name ? this.form.querySelector<HTMLElement>(`.field[data-field="${CSS.escape(name)}"]`) : null;
    if (!field || field.hidden) {
      this.formError.textContent = name ? `${name}: ${text}` : text;
      this.formError.hidden = false;
      return;
    }
    const msg = field.querySelector<HTMLElement>(".field-error")!;
    msg.textContent = text;
    msg.hidden = false;
    field.querySelector("input, select, textarea")?.setAttribute("aria-invalid", "true");
  }

  /** The server's problem, next to the field it names (else above the button). */
  showProblem(exc: unknown, onUnauthorized?: (text: string) => void): void {
    if (exc instanceof ProblemError) {
      const p = exc.problem;
      if (p.status === 401 && onUnauthorized) onUnauthorized(p.detail);
      const name = fieldFor(p.field, this.fields);
      this.showOne(name, name ? p.detail : `${p.status ? `${p.status} ${p.title ?? ""}: ` : ""}${p.detail}`);
    } else {
      this.showOne(null, String(exc));
    }
  }

  bind(check: () => Errors, send: () => Promise<void>): void {
    this.form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      this.clear();
      const errors = check();
      if (Object.keys(errors).length) { this.show(errors); return; }
      const button = this.form.querySelector<HTMLButtonElement>("button[type=submit]");
      if (button) button.disabled = true;
      send().catch(() => undefined).finally(() => { if (button) button.disabled = false; });
    });
  }
}

const NAME = /^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$/;

export function checkName(v: string, what: string): string | null {
  if (!v) return `${what} is required`;
  return NAME.test(v) ? null : `${what}: 1 to 64 of A-Z a-z 0-9 . _ -, starting with a letter or digit`;
}

/** An optional positive integer field: "" -> undefined. */
export function intField(v: string, errors: Errors, name: string, min = 1): number | undefined {
  if (!v) return undefined;
  const n = Number(v);
  if (!Number.isInteger(n) || n < min) { errors[name] = `a whole number ≥ ${min}`; return undefined; }
  return n;
}

export function floatField(v: string, errors: Errors, name: string): number | undefined {
  if (!v) return undefined;
  const n = Number(v);
  if (!Number.isFinite(n) || n <= 0) { errors[name] = "a number > 0"; return undefined; }
  return n;
}

/** "400, 400,400" -> [400, 400, 400]. */
export function layersField(v: string, errors: Errors, name: string): number[] | undefined {
  if (!v) return undefined;
  const parts = v.split(/[\s,x×]+/).filter(Boolean).map(Number);
  if (!parts.length || parts.some((n) => !Number.isInteger(n) || n < 1)) {
    errors[name] = "layer sizes: whole numbers ≥ 1, comma-separated (e.g. 400,400,400)";
    return undefined;
  }
  return parts;
}

export function jsonObjectField(v: string, errors: Errors, name: string): Record<string, unknown> {
  if (!v) return {};
  try {
    const parsed: unknown = JSON.parse(v);
    if (parsed && typeof parsed === "object" && !Array.isArray(parsed)) return parsed as Record<string, unknown>;
    errors[name] = "must be a JSON object, e.g. {\"device\": \"cpu\"}";
  } catch (exc) {
    errors[name] = `not JSON: ${(exc as Error).message}`;
  }
  return {};
}
