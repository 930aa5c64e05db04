// Builds src/rater.js and src/demo.js (three.js bundled in, no CDN at run time) into the backend's static files.
// The entries keep plain names, so templates can use {% static 'frontend/rater.js' %} (collectstatic's manifest
// then serves them by content hash, backend/settings.py). What both entries share - three.js and the player -
// goes into one chunk named for what it is, `player-<hash>.js`: the entries import it by a relative path that
// the manifest does not rewrite, so the hash in its own name is what keeps a new entry from loading a stale one.
import { defineConfig } from "vite";
import { fileURLToPath } from "node:url";

const PLAYER = /node_modules[\\/]three[\\/]|src[\\/]((controller|view|surface|figure|clock|clipformat|events|dom)\.js$|player\.css)/;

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
      output: {
        entryFileNames: "[name].js",
        chunkFileNames: "[name]-[hash].js",
        assetFileNames: "[name][extname]",
        codeSplitting: { groups: [{ name: "player", test: PLAYER }] },
      },
    },
  },
  test: {
    include: ["tests/**/*.test.js"],
    environment: "node",
  },
});
