// Who is signed in: the bearer key (kept for this browser tab) and the key cookie the API
// honours for media, downloads and event streams.
import { createContext, useCallback, useContext, useEffect, useMemo, useState, type ReactNode } from "react";
import { Api, ApiError } from "./api/client";
import type { SignedIn, User } from "./api/types";

const KEY = "grip.key";
const TOKEN_ID = "grip.tokenId"; // a password sign-in's token, revoked at sign-out

interface AuthValue {
  api: Api;
  user: User | null;
  /** true while a stored key is being checked on load */
  checking: boolean;
  /** `organization` only where the email has accounts with this password in several */
  signIn(email: string, password: string, organization?: string): Promise<void>;
  signInWithKey(key: string): Promise<void>;
  signOut(): Promise<void>;
}

const AuthContext = createContext<AuthValue | null>(null);

export function AuthProvider({ children }: { children: ReactNode }) {
  const [key, setKey] = useState<string | null>(() => sessionStorage.getItem(KEY));
  const [user, setUser] = useState<User | null>(null);
  const [checking, setChecking] = useState<boolean>(() => sessionStorage.getItem(KEY) !== null);

  const forget = useCallback(() => {
    sessionStorage.removeItem(KEY);
    sessionStorage.removeItem(TOKEN_ID);
    setKey(null);
    setUser(null);
  }, []);

  const api = useMemo(() => new Api(key, forget), [key, forget]);

  /** Check a key, set its cookie and keep it. */
  const adopt = useCallback(async (newKey: string, tokenId: number | null) => {
    const candidate = new Api(newKey);
    const me = await candidate.get<User>("/me");
    await candidate.post("/auth/cookie");
    sessionStorage.setItem(KEY, newKey);
    if (tokenId !== null) sessionStorage.setItem(TOKEN_ID, String(tokenId));
    else sessionStorage.removeItem(TOKEN_ID);
    setKey(newKey);
    setUser(me);
  }, []);

  useEffect(() => {
    const stored = sessionStorage.getItem(KEY);
    if (!stored) return;
    const tokenId = sessionStorage.getItem(TOKEN_ID);
    adopt(stored, tokenId === null ? null : Number(tokenId))
      .catch(() => forget())
      .finally(() => setChecking(false));
  }, [adopt, forget]);

  const value = useMemo<AuthValue>(
    () => ({
      api,
      user,
      checking,
      async signIn(email, password, organization) {
        const body = organization ? { email, password, organization } : { email, password };
        const got = await new Api(null).post<SignedIn>("/auth/token", body);
        await adopt(got.key, got.id);
      },
      async signInWithKey(k) {
        try {
          await adopt(k.trim(), null);
        } catch (e) {
          if (e instanceof ApiError && e.status === 401)
            throw new ApiError(401, "this API key is unknown, revoked or expired");
          throw e;
        }
      },
      async signOut() {
        const tokenId = sessionStorage.getItem(TOKEN_ID);
        try {
          if (tokenId !== null) await api.delete(`/keys/${tokenId}`);
          await api.delete("/auth/cookie");
        } catch {
          // signed out here whatever the server says
        }
        forget();
      },
    }),
    [api, user, checking, adopt, forget],
  );
  return <AuthContext.Provider value={value}>{children}</AuthContext.Provider>;
}

export function useAuth(): AuthValue {
  const v = useContext(AuthContext);
  if (!v) throw new Error("useAuth outside AuthProvider");
  return v;
}
