import react from "@vitejs/plugin-react";
import { defineConfig } from "vitest/config";

// The API serves the built files (web/dist) at `/`; `npm run dev` proxies the API instead.
export default defineConfig({
  plugins: [react()],
  // three.js alone is about 500 kB minified; it loads with the run page only
  build: { outDir: "dist", chunkSizeWarningLimit: 700 },
  server: { proxy: { "/api": process.env.GRIP_API_URL ?? "http://127.0.0.1:8000" } },
  test: { environment: "jsdom", include: ["src/**/*.test.{ts,tsx}"] },
});
