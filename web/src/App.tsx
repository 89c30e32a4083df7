// Routes of the dashboard. Every path but /signin needs a signed-in user.
import { Suspense, lazy, type ReactNode } from "react";
import { BrowserRouter, Navigate, Route, Routes, useLocation } from "react-router";
import { AuthProvider, useAuth } from "./auth";
import { Layout } from "./components/Layout";
import { SessionsPage } from "./pages/Sessions";
import { SignInPage } from "./pages/SignIn";
import { SubjectsPage } from "./pages/Subjects";
import { UploadPage } from "./pages/Upload";

// the run page and the report carry three.js and uPlot: loaded when first opened
const RunPage = lazy(() => import("./pages/RunPage").then((m) => ({ default: m.RunPage })));
const ReportPage = lazy(() => import("./pages/Report").then((m) => ({ default: m.ReportPage })));

function Loading() {
  return (
    <p className="loading" role="status">
      Loading…
    </p>
  );
}

function Private({ children, bare = false }: { children: ReactNode; bare?: boolean }) {
  const { user, checking } = useAuth();
  const location = useLocation();
  if (checking)
    return (
      <p className="loading" role="status">
        Signing in…
      </p>
    );
  if (!user) return <Navigate to="/signin" replace state={{ from: location.pathname + location.search }} />;
  const page = <Suspense fallback={<Loading />}>{children}</Suspense>;
  return bare ? page : <Layout>{page}</Layout>;
}

export function App() {
  return (
    <BrowserRouter>
      <AuthProvider>
        <Routes>
          <Route path="/signin" element={<SignInPage />} />
          <Route path="/" element={<Navigate to="/sessions" replace />} />
          <Route path="/sessions" element={<Private><SessionsPage /></Private>} />
          <Route path="/upload" element={<Private><UploadPage /></Private>} />
          <Route path="/subjects" element={<Private><SubjectsPage /></Private>} />
          <Route path="/runs/:runId" element={<Private><RunPage /></Private>} />
          <Route path="/runs/:runId/report" element={<Private bare><ReportPage /></Private>} />
          <Route path="*" element={<Private><NotFound /></Private>} />
        </Routes>
      </AuthProvider>
    </BrowserRouter>
  );
}

function NotFound() {
  return (
    <section>
      <h1>Page not found</h1>
      <p>
        Go to the <a href="/sessions">sessions</a>.
      </p>
    </section>
  );
}
