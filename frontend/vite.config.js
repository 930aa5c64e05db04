// Builds src/rater.js and src/demo.js (three.js bundled in, no CDN at run time) into the backend's static files under
// stable names, so templates can use {% static 'frontend/rater.js' %}.
import { defineConfig } from "vite";
import { fileURLToPath } from "node:url";

export default defineConfig({
  base: "./",
  build: {
    outDir: fileURLToPath(new URL("../backend/static/frontend", import.meta.url)),
    emptyOutDir: true,
    target: "es2022",
    sourcemap: false,
    chunkSizeWarningLimit: 800, // three.js is most of it
    rolldownOptions: {
      input: {
        rater: fileURLToPath(new URL("src/rater.js", import.meta.url)),
        demo: fileURLToPath(new URL("src/demo.js", import.meta.url)),
      },
      output: { entryFileNames: "[name].js", chunkFileNames: "[name].js", assetFileNames: "[name][extname]" },
    },
  },
  test: {
    include: ["tests/**/*.test.js"],
    environment: "node",
  },
});
