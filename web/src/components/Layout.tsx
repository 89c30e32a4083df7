// The page frame: skip link, navigation, who is signed in.
import { type ReactNode } from "react";
import { NavLink, useNavigate } from "react-router";
import { useAuth } from "../auth";

export function Layout({ children }: { children: ReactNode }) {
  const { user, signOut } = useAuth();
  const navigate = useNavigate();
  return (
    <>
      <a className="skip-link" href="#main">
        Skip to content
      </a>
      <header className="topbar no-print">
        <span className="brand" aria-label="GRIP gait dashboard">
          GRIP
        </span>
        <nav aria-label="Main">
          <NavLink to="/sessions">Sessions</NavLink>
          <NavLink to="/upload">Upload</NavLink>
          <NavLink to="/subjects">Subjects</NavLink>
        </nav>
        {user && (
          <div className="who">
            <span className="who-email">{user.email}</span>
            <button
              type="button"
              className="btn btn-quiet"
              onClick={async () => {
                await signOut();
                navigate("/signin");
              }}
            >
              Sign out
            </button>
          </div>
        )}
      </header>
      <main id="main" tabIndex={-1}>
        {children}
      </main>
    </>
  );
}

export function ErrorNote({ error }: { error: Error | undefined }) {
  if (!error) return null;
  return (
    <p className="error-note" role="alert">
      {error.message}
    </p>
  );
}
