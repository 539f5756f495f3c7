// One Vite app, several pages: the viewer at / (index.html, src/viewer/) and the console's dashboard at /console
// (console/index.html, src/console/), both on src/shared/.
import { resolve } from "node:path";
import { defineConfig } from "vitest/config";

const here = import.meta.dirname;

export default defineConfig({
  base: "./", // relative asset URLs: the service may serve the app under a prefix (e.g. /api/sim/)
  build: {
    outDir: "dist",
    emptyOutDir: true,
    chunkSizeWarningLimit: 1500,
    rollupOptions: {
      input: {
        viewer: resolve(here, "index.html"),
        console: resolve(here, "console/index.html"),
      },
    },
  },
  server: {
    // `npm run dev`: the service (default port 8100; NECKHEAD_SIM_URL overrides) behind the dev server.
    proxy: {
      "/v1": { target: process.env.NECKHEAD_SIM_URL ?? "http://127.0.0.1:8100", ws: true },
      // the console's page (/console/) in dev: `?api=/console-api` reaches `neckhead console` (NECKHEAD_CONSOLE_URL)
      "/console-api": { target: process.env.NECKHEAD_CONSOLE_URL ?? "http://127.0.0.1:8090",
        rewrite: (p) => p.replace(/^\/console-api/, "") },
    },
  },
  test: {
    include: ["test/**/*.test.ts"],
    environment: "node",
  },
});
