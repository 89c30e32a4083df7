// The sign-in form against a faked API: the organization is asked for after a 409 and sent.
import { fireEvent, render, screen, waitFor } from "@testing-library/react";
import { afterEach, beforeEach, describe, expect, it } from "vitest";
import { MemoryRouter, Route, Routes } from "react-router";
import { AuthProvider } from "../auth";
import { json, resetApi, stubApi } from "../testing/fakeApi";
import { SignInPage } from "./SignIn";

describe("SignInPage", () => {
  let tokenBodies: Record<string, string>[];
  beforeEach(() => {
    tokenBodies = [];
    stubApi((url, init) => {
      if (url !== "/api/v1/auth/token") return undefined;
      const body = JSON.parse(String(init?.body)) as Record<string, string>;
      tokenBodies.push(body);
      if (!body.organization)
        return json(409, { detail: "doc@clinic.test has accounts with this password in several organizations" });
      return json(200, { id: 7, key: "grip_token", name: "sign-in", kind: "token", prefix: "grip_tok" });
    });
  });
  afterEach(resetApi);

  it("asks for the organization when the email is ambiguous, then signs in with it", async () => {
    render(
      <MemoryRouter initialEntries={["/signin"]}>
        <AuthProvider>
          <Routes>
            <Route path="/signin" element={<SignInPage />} />
            <Route path="/sessions" element={<p>sessions page</p>} />
          </Routes>
        </AuthProvider>
      </MemoryRouter>,
    );
    expect(screen.queryByLabelText("Organization")).toBeNull();
    fireEvent.change(screen.getByLabelText("Email"), { target: { value: "doc@clinic.test" } });
    fireEvent.change(screen.getByLabelText("Password"), { target: { value: "a-long-passphrase" } });
    fireEvent.click(screen.getByRole("button", { name: "Sign in" }));
    await screen.findByText(/several organizations/);
    const org = await screen.findByLabelText("Organization");
    fireEvent.change(org, { target: { value: "clinic-b" } });
    fireEvent.click(screen.getByRole("button", { name: "Sign in" }));
    await screen.findByText("sessions page");
    await waitFor(() => expect(tokenBodies).toHaveLength(2));
    expect(tokenBodies[0].organization).toBeUndefined();
    expect(tokenBodies[1]).toEqual({ email: "doc@clinic.test", password: "a-long-passphrase", organization: "clinic-b" });
    expect(sessionStorage.getItem("grip.key")).toBe("grip_token");
  });
});
