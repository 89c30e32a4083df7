import { describe, expect, it, vi } from "vitest";
import { Api, ApiError, FORM, errorFrom, problemsByField, withQuery } from "./client";
import { subjectFieldMap, uploadFieldMap } from "../lib/fields";

describe("errorFrom", () => {
  it("reads the API's detail and problems", () => {
    const body = JSON.stringify({
      detail: "the upload has 2 problem(s)",
      problems: [
        { field: "imu_acc", problem: "non-finite samples in frames 3-9" },
        { field: "metadata.recorded_at", problem: "give a timezone" },
        { nonsense: true },
      ],
    });
    const e = errorFrom(422, body);
    expect(e).toBeInstanceOf(ApiError);
    expect(e.status).toBe(422);
    expect(e.detail).toBe("the upload has 2 problem(s)");
    expect(e.problems).toEqual([
      { field: "imu_acc", problem: "non-finite samples in frames 3-9" },
      { field: "metadata.recorded_at", problem: "give a timezone" },
    ]);
  });

  it("keeps a body that is not JSON as the detail", () => {
    const e = errorFrom(502, "<html>Bad gateway</html>", "Bad Gateway");
    expect(e.detail).toBe("<html>Bad gateway</html>");
    expect(e.problems).toEqual([]);
    expect(errorFrom(500, "", "Internal Server Error").detail).toBe("Internal Server Error");
  });

  it("names a network failure", () => {
    expect(errorFrom(0, "").detail).toMatch(/cannot be reached/);
  });
});

describe("problemsByField", () => {
  it("puts upload problems at their form fields", () => {
    const got = problemsByField(
      [
        { field: "metadata.recorded_at", problem: "give a timezone, e.g. 2026-03-01T09:30:00Z" },
        { field: "metadata.subject_id", problem: "no subject 99 in your organization" },
        { field: "metadata.notes", problem: "String should have at most 10000 characters" },
        { field: "imu_acc", problem: "non-finite samples in frames 3-9" },
        { field: "meta.subject.height_m", problem: "missing: the subject's height is required" },
        { field: "file", problem: "the upload exceeds the limit of 3 MB" },
        { field: "metadata", problem: "is not valid JSON" },
        { field: "metadata.height_m", problem: "Extra inputs are not permitted" },
      ],
      uploadFieldMap,
    );
    expect(got.recorded_at).toEqual(["give a timezone, e.g. 2026-03-01T09:30:00Z"]);
    expect(got.subject).toEqual(["no subject 99 in your organization"]);
    expect(got.notes).toHaveLength(1);
    expect(got.file).toEqual([
      "imu_acc: non-finite samples in frames 3-9",
      "meta.subject.height_m: missing: the subject's height is required",
      "the upload exceeds the limit of 3 MB",
    ]);
    expect(got[FORM]).toEqual([
      "metadata: is not valid JSON",
      "metadata.height_m: Extra inputs are not permitted",
    ]);
  });

  it("puts subject problems at the subject form's fields", () => {
    const got = problemsByField(
      [
        { field: "height_m", problem: "Input should be less than or equal to 2.5" },
        { field: "mass_kg", problem: "Input should be greater than or equal to 10" },
        { field: "code", problem: "String should have at least 1 character" },
        { field: "colour", problem: "Extra inputs are not permitted" },
      ],
      subjectFieldMap,
    );
    expect(got.height).toEqual(["Input should be less than or equal to 2.5"]);
    expect(got.mass).toHaveLength(1);
    expect(got.subject_code).toHaveLength(1);
    expect(got[FORM]).toEqual(["colour: Extra inputs are not permitted"]);
  });
});

describe("Api", () => {
  const reply = (status: number, body: unknown) =>
    new Response(body === undefined ? null : JSON.stringify(body), {
      status,
      headers: { "Content-Type": "application/json" },
    });

  it("sends the bearer key and JSON, and parses the answer", async () => {
    const fetchImpl = vi.fn(async (..._args: Parameters<typeof fetch>) => reply(201, { id: 7, code: "P-7" }));
    const api = new Api("grip_secret", () => {}, fetchImpl);
    const got = await api.post<{ id: number }>("/subjects", { code: "P-7" });
    expect(got.id).toBe(7);
    const [url, init] = fetchImpl.mock.calls[0];
    expect(url).toBe("/api/v1/subjects");
    expect(init?.method).toBe("POST");
    expect((init?.headers as Record<string, string>).Authorization).toBe("Bearer grip_secret");
    expect(init?.body).toBe('{"code":"P-7"}');
  });

  it("turns a 422 into an ApiError with the problems", async () => {
    const api = new Api("k", () => {}, async () =>
      reply(422, { detail: "the request has 1 problem(s)", problems: [{ field: "height_m", problem: "too tall" }] }),
    );
    await expect(api.post("/subjects", {})).rejects.toMatchObject({
      status: 422,
      problems: [{ field: "height_m", problem: "too tall" }],
    });
  });

  it("reports a 401 with a key as signed out", async () => {
    const onUnauthorized = vi.fn();
    const api = new Api("expired", onUnauthorized, async () => reply(401, { detail: "the key is unknown, revoked or expired" }));
    await expect(api.get("/me")).rejects.toMatchObject({ status: 401, detail: "the key is unknown, revoked or expired" });
    expect(onUnauthorized).toHaveBeenCalledOnce();
  });

  it("answers 204 with undefined and puts the query in the URL", async () => {
    const fetchImpl = vi.fn(async (..._args: Parameters<typeof fetch>) => new Response(null, { status: 204 }));
    const api = new Api("k", () => {}, fetchImpl);
    expect(await api.get("/runs", { status: "running", session_id: null, limit: 5 })).toBeUndefined();
    expect(fetchImpl.mock.calls[0][0]).toBe("/api/v1/runs?status=running&limit=5");
  });

  it("maps a network failure to status 0", async () => {
    const api = new Api("k", () => {}, async () => {
      throw new TypeError("Failed to fetch");
    });
    await expect(api.get("/me")).rejects.toMatchObject({ status: 0 });
  });
});

describe("withQuery", () => {
  it("leaves out empty values and encodes the rest", () => {
    expect(withQuery("/x")).toBe("/x");
    expect(withQuery("/x", { a: undefined, b: null })).toBe("/x");
    expect(withQuery("/x", { q: "a b&c", n: 0 })).toBe("/x?q=a+b%26c&n=0");
  });
});
