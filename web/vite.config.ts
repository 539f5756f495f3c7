// One Vite app, several pages: the viewer at / (index.html, src/viewer/); the console (/console) joins later as
// console/index.html with its own src/console/, both on src/shared/ (the stream client and the generated proto).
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
      },
    },
  },
  server: {
    // `npm run dev`: the service (default port 8100; NECKHEAD_SIM_URL overrides) behind the dev server.
    proxy: {
      "/v1": { target: process.env.NECKHEAD_SIM_URL ?? "http://127.0.0.1:8100", ws: true },
    },
  },
  test: {
    include: ["test/**/*.test.ts"],
    environment: "node",
  },
});
