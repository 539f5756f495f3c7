// The simulation service's HTTP API and stream URLs, relative to the page (with an optional `?api=` prefix, e.g.
// `?api=/api/sim` when the stack serves the service under a prefix).

export interface SessionInfo {
  id: string;
  model?: string;
  controller?: string;
  scenario?: string;
  stream?: string;
}

export interface CreateSession {
  model?: string;
  controller?: string;
  scenario?: string;
}

export class ApiError extends Error {
  constructor(readonly status: number, message: string) {
    super(message);
  }
}

/** The access token from `?token=` (the service requires one in prod), or "". */
export function apiToken(search: string): string {
  return new URLSearchParams(search).get("token") ?? "";
}

/** The API prefix from `?api=` ("" when absent), without a trailing slash. */
export function apiPrefix(search: string): string {
  const raw = new URLSearchParams(search).get("api") ?? "";
  return raw.replace(/\/+$/, "");
}

export class SimApi {
  /** `prefix`: "" (the service's own origin and root) or a path such as "/api/sim". */
  constructor(readonly prefix: string, readonly base: string = globalThis.location?.href ?? "http://localhost/",
              readonly token = "") {}

  /** An absolute http(s) URL of an API path ("/v1/..."). */
  url(path: string): string {
    const rel = this.prefix ? `${this.prefix}${path}` : `.${path}`;
    return new URL(rel, this.base).toString();
  }

  /** The ws(s) URL of a session's stream. */
  streamUrl(sessionId: string): string {
    const u = new URL(this.url(`/v1/sessions/${encodeURIComponent(sessionId)}/stream`));
    u.protocol = u.protocol === "https:" ? "wss:" : "ws:";
    if (this.token) u.searchParams.set("token", this.token);
    return u.toString();
  }

  async createSession(body: CreateSession): Promise<SessionInfo> {
    const clean = Object.fromEntries(Object.entries(body).filter(([, v]) => v !== undefined && v !== ""));
    const r = await fetch(this.url("/v1/sessions"), {
      method: "POST",
      headers: { "content-type": "application/json", ...(this.token ? { authorization: `Bearer ${this.token}` } : {}) },
      body: JSON.stringify(clean),
    });
    if (r.status !== 201 && r.status !== 200) {
      throw new ApiError(r.status, `POST /v1/sessions: ${r.status} ${await r.text()}`);
    }
    return (await r.json()) as SessionInfo;
  }
}
