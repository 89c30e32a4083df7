// The API client: bearer-key requests, errors as ApiError with the server's field problems.
import type { Problem } from "./types";

export const API_BASE = "/api/v1";

/** A failed request: HTTP status, the server's `detail` and its `problems` by field. */
export class ApiError extends Error {
  readonly status: number;
  readonly detail: string;
  readonly problems: Problem[];

  constructor(status: number, detail: string, problems: Problem[] = []) {
    super(detail);
    this.name = "ApiError";
    this.status = status;
    this.detail = detail;
    this.problems = problems;
  }
}

function isProblem(p: unknown): p is Problem {
  return (
    typeof p === "object" &&
    p !== null &&
    typeof (p as Problem).field === "string" &&
    typeof (p as Problem).problem === "string"
  );
}

/** The ApiError for a response's status and body text (JSON `{detail, problems}` or not). */
export function errorFrom(status: number, body: string, statusText = ""): ApiError {
  let detail = body.trim() || statusText || `HTTP ${status}`;
  let problems: Problem[] = [];
  try {
    const parsed: unknown = JSON.parse(body);
    if (parsed && typeof parsed === "object") {
      const d = (parsed as { detail?: unknown }).detail;
      if (typeof d === "string") detail = d;
      const ps = (parsed as { problems?: unknown }).problems;
      if (Array.isArray(ps)) problems = ps.filter(isProblem);
    }
  } catch {
    // not JSON: the text is the detail
  }
  if (status === 0) detail = "the server cannot be reached; check the connection and retry";
  return new ApiError(status, detail, problems);
}

/** Where a server problem belongs in a form: the form field, and whether the message should
 * name the server's field (a problem in an array of the uploaded file, shown at the file). */
export interface FieldTarget {
  field: string;
  qualify?: boolean;
}
/** Form target of a server problem field, or null for problems about the whole form. */
export type FieldMap = (serverField: string) => FieldTarget | null;

export const FORM = "_form";

/** The server's problems grouped by form field; problems no field claims go under "_form",
 * named by their server field. */
export function problemsByField(problems: Problem[], map: FieldMap): Record<string, string[]> {
  const out: Record<string, string[]> = {};
  for (const p of problems) {
    const target = map(p.field) ?? { field: FORM, qualify: true };
    const text = target.qualify && p.field ? `${p.field}: ${p.problem}` : p.problem;
    (out[target.field] ??= []).push(text);
  }
  return out;
}

type Query = Record<string, string | number | boolean | null | undefined>;

export function withQuery(path: string, query?: Query): string {
  if (!query) return path;
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(query)) if (v !== undefined && v !== null) q.set(k, String(v));
  const s = q.toString();
  return s ? `${path}?${s}` : path;
}

export interface UploadProgress {
  loaded: number;
  total: number;
}

/** Requests under /api/v1 with `Authorization: Bearer <key>`. */
export class Api {
  constructor(
    readonly key: string | null,
    private readonly onUnauthorized: () => void = () => {},
    private readonly fetchImpl: typeof fetch = (...args) => fetch(...args),
  ) {}

  private headers(extra?: Record<string, string>): Record<string, string> {
    return { ...(this.key ? { Authorization: `Bearer ${this.key}` } : {}), ...extra };
  }

  async request<T>(method: string, path: string, body?: unknown, query?: Query): Promise<T> {
    let resp: Response;
    try {
      resp = await this.fetchImpl(API_BASE + withQuery(path, query), {
        method,
        headers: this.headers(body === undefined ? {} : { "Content-Type": "application/json" }),
        body: body === undefined ? undefined : JSON.stringify(body),
        credentials: "same-origin",
      });
    } catch {
      throw errorFrom(0, "");
    }
    if (!resp.ok) {
      const err = errorFrom(resp.status, await resp.text(), resp.statusText);
      if (resp.status === 401 && this.key) this.onUnauthorized();
      throw err;
    }
    if (resp.status === 204) return undefined as T;
    return (await resp.json()) as T;
  }

  get<T>(path: string, query?: Query): Promise<T> {
    return this.request<T>("GET", path, undefined, query);
  }
  post<T>(path: string, body?: unknown): Promise<T> {
    return this.request<T>("POST", path, body);
  }
  patch<T>(path: string, body: unknown): Promise<T> {
    return this.request<T>("PATCH", path, body);
  }
  delete<T>(path: string): Promise<T> {
    return this.request<T>("DELETE", path);
  }

  /** POST a multipart form (XMLHttpRequest, for upload progress); resolves with the status
   * code and the JSON body, rejects with an ApiError. */
  upload<T>(
    path: string,
    form: FormData,
    onProgress?: (p: UploadProgress) => void,
  ): Promise<{ status: number; body: T }> {
    return new Promise((resolve, reject) => {
      const xhr = new XMLHttpRequest();
      xhr.open("POST", API_BASE + path);
      for (const [k, v] of Object.entries(this.headers())) xhr.setRequestHeader(k, v);
      xhr.upload.onprogress = (e) => {
        if (onProgress && e.lengthComputable) onProgress({ loaded: e.loaded, total: e.total });
      };
      xhr.onerror = () => reject(errorFrom(0, ""));
      xhr.onload = () => {
        if (xhr.status >= 200 && xhr.status < 300) {
          resolve({ status: xhr.status, body: JSON.parse(xhr.responseText) as T });
          return;
        }
        if (xhr.status === 401 && this.key) this.onUnauthorized();
        reject(errorFrom(xhr.status, xhr.responseText, xhr.statusText));
      };
      xhr.send(form);
    });
  }
}
