// The upload form against a faked API: the server's 422 problems appear at their fields.
import { act, fireEvent, render, screen, waitFor } from "@testing-library/react";
import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import { MemoryRouter, Route, Routes } from "react-router";
import { AuthProvider } from "../auth";
import { json, resetApi, stubApi } from "../testing/fakeApi";
import { UploadPage } from "./Upload";

/** An XMLHttpRequest that answers every send with the next canned reply. */
class FakeXhr {
  static replies: { status: number; body: unknown }[] = [];
  static sent: { url: string; headers: Record<string, string>; form: FormData }[] = [];
  status = 0;
  statusText = "";
  responseText = "";
  upload = { onprogress: null as null | ((e: ProgressEvent) => void) };
  onload: null | (() => void) = null;
  onerror: null | (() => void) = null;
  private url = "";
  private headers: Record<string, string> = {};
  open(_method: string, url: string) {
    this.url = url;
  }
  setRequestHeader(k: string, v: string) {
    this.headers[k] = v;
  }
  send(form: FormData) {
    FakeXhr.sent.push({ url: this.url, headers: this.headers, form });
    const reply = FakeXhr.replies.shift()!;
    this.status = reply.status;
    this.responseText = JSON.stringify(reply.body);
    setTimeout(() => this.onload?.(), 0);
  }
}

function renderUpload() {
  return render(
    <MemoryRouter initialEntries={["/upload"]}>
      <AuthProvider>
        <Routes>
          <Route path="/upload" element={<UploadPage />} />
          <Route path="/runs/:id" element={<p>run page</p>} />
        </Routes>
      </AuthProvider>
    </MemoryRouter>,
  );
}

describe("UploadPage", () => {
  beforeEach(() => {
    sessionStorage.setItem("grip.key", "grip_test_key");
    FakeXhr.replies = [];
    FakeXhr.sent = [];
    vi.stubGlobal("XMLHttpRequest", FakeXhr);
    stubApi((url, init) => {
      if (url.startsWith("/api/v1/subjects") && (init?.method ?? "GET") === "GET")
        return json(200, { items: [{ id: 3, code: "P-003", height_m: 1.7, mass_kg: 70 }], total: 1, limit: 200, offset: 0 });
      if (url === "/api/v1/subjects")
        return json(422, {
          detail: "the request has 1 problem(s)",
          problems: [{ field: "height_m", problem: "Input should be less than or equal to 2.5" }],
        });
      return undefined;
    });
  });
  afterEach(resetApi);

  it("shows the server's problems at the file and metadata fields", async () => {
    renderUpload();
    await screen.findByRole("option", { name: /P-003/ });
    const file = new File([new Uint8Array([1, 2, 3])], "walk.npz");
    fireEvent.drop(screen.getByTestId("dropzone"), { dataTransfer: { files: [file] } });
    expect(screen.getByText(/walk\.npz/)).toBeTruthy();
    fireEvent.change(screen.getByLabelText("Subject"), { target: { value: "3" } });
    fireEvent.change(screen.getByLabelText("Notes"), { target: { value: "after surgery" } });
    FakeXhr.replies.push({
      status: 422,
      body: {
        detail: "the upload has 2 problem(s)",
        problems: [
          { field: "imu_acc", problem: "non-finite samples in frames 10-20" },
          { field: "metadata.notes", problem: "too long" },
        ],
      },
    });
    await act(async () => {
      fireEvent.click(screen.getByRole("button", { name: "Upload and process" }));
    });
    const fileErrors = await waitFor(() => {
      const el = document.querySelector('[data-error-for="file"]');
      expect(el).not.toBeNull();
      return el!;
    });
    expect(fileErrors.textContent).toContain("imu_acc: non-finite samples in frames 10-20");
    expect(document.querySelector('[data-error-for="notes"]')!.textContent).toContain("too long");
    expect(screen.getByLabelText("Notes").getAttribute("aria-invalid")).toBe("true");
    expect(screen.getByText(/The upload was not accepted: 2 problems/)).toBeTruthy();
    const sent = FakeXhr.sent[0];
    expect(sent.url).toBe("/api/v1/sessions");
    expect(sent.headers.Authorization).toBe("Bearer grip_test_key");
    expect(JSON.parse(sent.form.get("metadata") as string)).toEqual({ subject_id: 3, notes: "after surgery" });
    expect((sent.form.get("file") as File).name).toBe("walk.npz");
  });

  it("shows a new subject's problems at its fields and does not upload", async () => {
    renderUpload();
    await screen.findByRole("option", { name: /P-003/ });
    fireEvent.change(screen.getByLabelText(/^Session file/), {
      target: { files: [new File(["x"], "walk.npz")] },
    });
    fireEvent.change(screen.getByLabelText("Subject"), { target: { value: "new" } });
    fireEvent.change(screen.getByLabelText("Subject code"), { target: { value: "P-9" } });
    fireEvent.change(screen.getByLabelText("Height (m)"), { target: { value: "3.1" } });
    await act(async () => {
      fireEvent.click(screen.getByRole("button", { name: "Upload and process" }));
    });
    await waitFor(() =>
      expect(document.querySelector('[data-error-for="height"]')?.textContent).toContain("less than or equal to 2.5"),
    );
    expect(FakeXhr.sent).toHaveLength(0);
  });

  it("asks for a file before sending anything", async () => {
    renderUpload();
    await screen.findByRole("option", { name: /P-003/ });
    await act(async () => {
      fireEvent.click(screen.getByRole("button", { name: "Upload and process" }));
    });
    expect(document.querySelector('[data-error-for="file"]')?.textContent).toMatch(/choose a session file/);
    expect(FakeXhr.sent).toHaveLength(0);
  });

  it("goes to the run page once the upload is accepted", async () => {
    renderUpload();
    await screen.findByRole("option", { name: /P-003/ });
    fireEvent.change(screen.getByLabelText(/^Session file/), { target: { files: [new File(["x"], "ok.npz")] } });
    FakeXhr.replies.push({ status: 201, body: { session: { id: 4 }, run: { id: 12 }, created: true } });
    await act(async () => {
      fireEvent.click(screen.getByRole("button", { name: "Upload and process" }));
    });
    await screen.findByText("run page");
  });
});
