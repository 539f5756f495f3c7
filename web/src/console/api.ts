// The console's HTTP API (services/neckhead/console/app.py), every URL relative to the page's origin:
// `?api=PREFIX` (e.g. `/api/console` in the one-origin stack) or, by default, the prefix the page is served under
// (`/console` -> "", `/x/console/` -> "/x"). Errors are RFC 9457 problem+json naming the field at fault.

export interface Problem {
  status: number;
  title?: string;
  detail: string;
  field?: string;
  instance?: string;
}

export class ProblemError extends Error {
  constructor(readonly problem: Problem) {
    super(problem.detail);
  }
  get status(): number { return this.problem.status; }
  get field(): string | undefined { return this.problem.field; }
}

/** The API prefix: `?api=` when given, else the path before `/console` ("" at the console's own root). */
export function consolePrefix(search: string, pathname: string): string {
  const given = new URLSearchParams(search).get("api");
  if (given !== null) return given.replace(/\/+$/, "");
  const m = /^(.*?)\/console(?:\.html)?(?:\/.*)?$/.exec(pathname);
  return m ? m[1]!.replace(/\/+$/, "") : "";
}

/** A problem+json body (or anything else an error response carried) as a Problem. */
export function toProblem(status: number, body: unknown, fallback: string): Problem {
  if (body && typeof body === "object") {
    const b = body as Record<string, unknown>;
    const detail = typeof b.detail === "string" ? b.detail :
      Array.isArray(b.detail) ? b.detail.map((d) => JSON.stringify(d)).join("; ") : fallback;
    return { status: typeof b.status === "number" ? b.status : status, detail,
      title: typeof b.title === "string" ? b.title : undefined,
      field: typeof b.field === "string" && b.field ? b.field : undefined,
      instance: typeof b.instance === "string" ? b.instance : undefined };
  }
  return { status, detail: typeof body === "string" && body ? body : fallback };
}

/** Which of a form's fields a problem names: exact, then without the `config.` / `body.` prefix (the run form's
 *  fields are TrainConfig fields), then the longest dotted prefix (`model.mjcf` -> `model`); null: the form. */
export function fieldFor(problemField: string | undefined, fields: readonly string[]): string | null {
  if (!problemField) return null;
  const have = new Set(fields);
  const candidates = [problemField, problemField.replace(/^(body|config)\./, "")];
  for (const c of candidates) if (have.has(c)) return c;
  const parts = problemField.split(".");
  for (let n = parts.length - 1; n >= 1; n--) {
    const p = parts.slice(0, n).join(".");
    if (have.has(p)) return p;
    const stripped = p.replace(/^(body|config)\./, "");
    if (have.has(stripped)) return stripped;
  }
  // `config.hidden.0` -> `hidden`
  const last = parts.find((p, i) => i > 0 && have.has(p));
  return last ?? null;
}

const KEY_STORAGE = "neckhead.console.adminKey";

export function loadKey(): string {
  try { return sessionStorage.getItem(KEY_STORAGE) ?? ""; } catch { return ""; }
}

export function saveKey(key: string): void {
  try {
    if (key) sessionStorage.setItem(KEY_STORAGE, key);
    else sessionStorage.removeItem(KEY_STORAGE);
  } catch { /* storage disabled: the key lives for this page only */ }
}

export class ConsoleApi {
  key = "";
  constructor(readonly prefix: string, readonly base: string = globalThis.location?.href ?? "http://localhost/") {}

  url(path: string): string {
    return new URL(`${this.prefix}${path}`, this.base).toString();
  }

  private headers(json: boolean): Record<string, string> {
    const h: Record<string, string> = { accept: "application/json, application/problem+json" };
    if (json) h["content-type"] = "application/json";
    if (this.key) h.authorization = `Bearer ${this.key}`;
    return h;
  }

  async request<T>(method: "GET" | "POST", path: string, body?: unknown): Promise<T> {
    let r: Response;
    try {
      r = await fetch(this.url(path), { method, headers: this.headers(body !== undefined),
        body: body === undefined ? undefined : JSON.stringify(body) });
    } catch (exc) {
      throw new ProblemError({ status: 0, detail: `the console did not answer (${String(exc)})` });
    }
    const text = await r.text();
    let parsed: unknown = text;
    try { parsed = text ? JSON.parse(text) : null; } catch { /* not JSON */ }
    if (!r.ok) throw new ProblemError(toProblem(r.status, parsed, `${method} ${path}: ${r.status} ${r.statusText}`));
    return parsed as T;
  }

  get<T>(path: string): Promise<T> { return this.request<T>("GET", path); }
  post<T>(path: string, body: unknown = {}): Promise<T> { return this.request<T>("POST", path, body); }
}

/** The live viewer on a registered model: `/?controller=<inference URL>/<model>` (the sim service builds an
 *  inference-API controller from such a spec). `viewer` is the viewer's page (default `/`, or `?viewer=` of the
 *  console's page); in the one-origin stack (`?api=.../api/console`) it is `/` with `?api=/api/sim`. */
export function viewerLink(inferenceUrl: string, model: string, search: string, consoleApi: string): string {
  const params = new URLSearchParams(search);
  let viewer = params.get("viewer");
  if (viewer === null) {
    const stack = /^(.*)\/api\/console$/.exec(consoleApi);
    viewer = stack ? `${stack[1]}/?api=${stack[1]}/api/sim` : "/";
  }
  const [path, query = ""] = viewer.split("?", 2) as [string, string?];
  const q = new URLSearchParams(query);
  q.set("controller", `${inferenceUrl.replace(/\/+$/, "")}/${model}`);
  return `${path || "/"}?${q.toString()}`;
}

/** The inference API's URL as the sim service should use it: relative ones (`/api/inference`) made absolute
 *  on the page's origin, since the spec must be a full http(s) URL. */
export function absoluteInference(url: string, base: string): string {
  try { return new URL(url, base).toString().replace(/\/+$/, ""); } catch { return url; }
}
