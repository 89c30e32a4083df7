// Sign in with email and password (a token from POST /auth/token), or with an API key. Emails
// are unique per organization: the organization is asked for only when the API answers 409
// (the password is right for the email's accounts in several organizations).
import { useState, type FormEvent } from "react";
import { ApiError } from "../api/client";
import { Navigate, useLocation, useNavigate } from "react-router";
import { useAuth } from "../auth";
import { Field } from "../components/Field";

export function SignInPage() {
  const { user, signIn, signInWithKey } = useAuth();
  const navigate = useNavigate();
  const location = useLocation();
  const from = (location.state as { from?: string } | null)?.from ?? "/sessions";
  const [email, setEmail] = useState("");
  const [password, setPassword] = useState("");
  const [organization, setOrganization] = useState("");
  const [askOrganization, setAskOrganization] = useState(false);
  const [key, setKey] = useState("");
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  if (user) return <Navigate to={from} replace />;

  const submit = (how: () => Promise<void>) => async (e: FormEvent) => {
    e.preventDefault();
    setBusy(true);
    setError(null);
    try {
      await how();
      navigate(from, { replace: true });
    } catch (err) {
      if (err instanceof ApiError && err.status === 409) setAskOrganization(true);
      setError((err as Error).message);
    } finally {
      setBusy(false);
    }
  };

  return (
    <main id="main" className="signin">
      <h1>GRIP gait dashboard</h1>
      <form className="card" onSubmit={submit(() => signIn(email, password, askOrganization ? organization.trim() : undefined))} aria-labelledby="signin-title">
        <h2 id="signin-title">Sign in</h2>
        <Field label="Email" name="email">
          <input type="email" autoComplete="username" required value={email} onChange={(e) => setEmail(e.target.value)} />
        </Field>
        <Field label="Password" name="password">
          <input
            type="password"
            autoComplete="current-password"
            required
            value={password}
            onChange={(e) => setPassword(e.target.value)}
          />
        </Field>
        {askOrganization && (
          <Field label="Organization" name="organization" hint="your email has accounts in several">
            <input required value={organization} onChange={(e) => setOrganization(e.target.value)} />
          </Field>
        )}
        {error && (
          <p className="error-note" role="alert">
            {error}
          </p>
        )}
        <button className="btn btn-primary" type="submit" disabled={busy}>
          {busy ? "Signing in…" : "Sign in"}
        </button>
      </form>
      <details className="card">
        <summary>Sign in with an API key</summary>
        <form onSubmit={submit(() => signInWithKey(key))}>
          <Field label="API key" name="api_key" hint="from grip admin create-key">
            <input type="password" autoComplete="off" required value={key} onChange={(e) => setKey(e.target.value)} />
          </Field>
          <button className="btn" type="submit" disabled={busy}>
            Sign in with key
          </button>
        </form>
      </details>
    </main>
  );
}
