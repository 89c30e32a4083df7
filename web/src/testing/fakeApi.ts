// A faked API for page tests: the signed-in clinician, the session cookie, and a 404 naming
// any URL the test does not answer.
import { cleanup } from "@testing-library/react";
import { vi } from "vitest";

export const json = (status: number, body: unknown) =>
  new Response(JSON.stringify(body), { status, headers: { "Content-Type": "application/json" } });

/** Stub `fetch`: `answer` first (undefined: not one of the test's routes), then the
 * signed-in user's routes. */
export function stubApi(answer: (url: string, init?: RequestInit) => Response | undefined) {
  vi.stubGlobal(
    "fetch",
    vi.fn(async (url: string, init?: RequestInit) => {
      const own = answer(url, init);
      if (own) return own;
      if (url === "/api/v1/me") return json(200, { id: 1, email: "doc@clinic.test", role: "clinician", created_at: "" });
      if (url === "/api/v1/auth/cookie") return new Response(null, { status: 204 });
      return json(404, { detail: `unexpected ${url}` });
    }),
  );
}

/** After each page test: unmount, restore the stubbed globals, forget the stored key. */
export function resetApi() {
  cleanup();
  vi.unstubAllGlobals();
  sessionStorage.clear();
}
