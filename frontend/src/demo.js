// Entry point for the visitor demo (/, /demo/, /demo/r/<uid>/, variants, tokens): submits requests to the
// demo API, follows them (queue position, progress), renders results as cards with the three.js player.
// Every text from the server or the visitor goes in through textContent, so HTML in a prompt stays inert.
import css from "./player.css?inline";
import { mountPlayers, installPageShortcuts } from "./controller.js";
import { attachCounter, revealResult } from "./demo_ui.js";
import { injectStyle, el as h } from "./dom.js";

let demo = { urls: {} }; // the page's settings (#demo-config: the API's URLs), read once at start

function csrf() {
  const m = document.cookie.match(/(?:^|;\s*)csrftoken=([^;]+)/);
  return m ? decodeURIComponent(m[1]) : document.querySelector("input[name=csrfmiddlewaretoken]")?.value || "";
}

export async function api(url, { method = "GET", json, form } = {}) {
  const headers = { "X-CSRFToken": csrf(), Accept: "application/json" };
  let body;
  if (json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(json);
  } else if (form) body = form;
  let resp;
  try {
    resp = await fetch(url, { method, headers, body, credentials: "same-origin" });
  } catch (e) {
    return { status: 0, data: { error: `The demo server cannot be reached (${e.message}).` } };
  }
  let data;
  try {
    data = await resp.json();
  } catch {
    data = { error: `The server answered ${resp.status} ${resp.statusText}.` };
  }
  return { status: resp.status, data };
}

const pending = (d) => d && (d.status === "queued" || d.status === "running");

/** Poll a request until it finishes. The server never holds a poll open, so the page asks every 100 ms for the
 * first 3 s (a warm model answers in a fraction of a second), then less and less often, up to once a second. */
export function pollDelay(n) {
  return n < 30 ? 100 : Math.min(1000, 100 * 1.2 ** (n - 30));
}

export async function follow(data, onUpdate) {
  onUpdate(data);
  for (let n = 0; pending(data); n++) {
    await new Promise((r) => setTimeout(r, pollDelay(n)));
    const { status, data: next } = await api(data.poll);
    if (status !== 200) {
      await new Promise((r) => setTimeout(r, 1000));
      continue;
    }
    data = next;
    onUpdate(data);
  }
  return data;
}

function statusLine(data) {
  if (data.status === "queued") {
    return data.queue_position > 1 ? `Queued: ${data.queue_position - 1} request(s) ahead of yours.`
      : "Queued: yours is next.";
  }
  if (data.status === "running") return `Running: ${data.progress?.stage || "on a model worker"}…`;
  if (data.status === "failed") return "It did not work.";
  return "";
}

/** The status box: queue position, progress bar, notices, errors. */
export function showStatus(box, data, error) {
  box.replaceChildren();
  box.hidden = false;
  if (error) {
    box.append(h("p", { class: "msg msg-error", role: "alert", text: error }));
    return;
  }
  const line = statusLine(data);
  if (line) box.append(h("p", { class: "demo-state", text: line }));
  if (pending(data)) {
    const p = data.progress || {};
    const total = p.total || 1;
    box.append(h("progress", { class: "demo-progress", max: String(total), value: String(p.done || 0),
      "aria-label": "Progress" }));
  }
  if (data.waiting_message) box.append(h("p", { class: "msg msg-error", role: "alert", text: data.waiting_message }));
  if (data.error) box.append(h("p", { class: "msg msg-error", role: "alert", text: `The model workers said: ${data.error}` }));
  if (data.notices?.length) {
    box.append(h("ul", { class: "demo-notices" }, ...data.notices.map((n) => h("li", { class: "msg", text: n }))));
  }
  if (!box.children.length) box.hidden = true;
}

function player(motion, label) {
  return h("div", { class: "motion-player", ...motion.player, "data-label": label ?? null });
}

function captionsList(captions) {
  // The captions as realised English; the model's own words (lemmas) one click away.
  const rawBeam = captions.raw_beam ?? captions.beam;
  const rawSamples = captions.raw_samples ?? captions.samples;
  return h("div", { class: "demo-captions" },
    h("p", {}, h("strong", { text: "Beam search: " }), h("span", { class: "caption-beam", text: captions.beam || "(empty caption)" })),
    h("p", { class: "muted", text: "Sampled (top-k 3):" }),
    h("ol", { class: "caption-samples" }, ...captions.samples.map((c) => h("li", { text: c || "(empty caption)" }))),
    h("details", { class: "caption-raw" },
      h("summary", { text: "The model's words" }),
      h("p", { class: "muted", text: "The model's vocabulary is lemmatised; the captions above are its words inflected (verbs agreeing with their subject, plurals after numbers)." }),
      h("p", {}, h("strong", { text: "Beam search: " }), h("span", { class: "caption-raw-beam", text: rawBeam || "(empty caption)" })),
      h("ol", { class: "caption-raw-samples" }, ...rawSamples.map((c) => h("li", { text: c || "(empty caption)" })))));
}

async function describeInto(target, payload, statusBox) {
  const box = statusBox || target.appendChild(h("div", { class: "demo-status", role: "status" }));
  box.hidden = false;
  box.replaceChildren(h("p", { class: "demo-state", text: "Sending…" }));
  const { status, data } = await api(demo.urls.describe, payload);
  if (status >= 400 || status === 0) return showStatus(box, null, data.error);
  const done = await follow(data, (d) => showStatus(box, d));
  if (done.status === "done") {
    target.querySelector(".demo-captions")?.remove();
    target.append(captionsList(done.captions));
  }
  return done;
}

async function renderVideo(motion, holder) {
  holder.replaceChildren(h("span", { class: "muted", text: "Rendering the video on a model worker…" }),
    h("progress", { class: "demo-progress", max: "1", value: "0", "aria-label": "Render progress" }));
  const { status, data } = await api(motion.previews.render, { method: "POST" });
  if (status >= 400) return holder.replaceChildren(h("span", { class: "error", text: data.error }));
  for (;;) {
    const { data: s } = await api(motion.previews.status);
    if (s.error) return holder.replaceChildren(h("span", { class: "error", text: s.error }));
    if (s.formats?.mp4 && s.formats?.gif) break;
    const bar = holder.querySelector("progress");
    if (bar && s.total) { bar.max = String(s.total); bar.value = String(s.done); }
    await new Promise((r) => setTimeout(r, 1000));
  }
  holder.replaceChildren(videoLinks(motion));
}

function videoLinks(motion) {
  return h("span", {}, h("a", { href: motion.downloads.mp4, download: "", text: "MP4" }), " · ",
    h("a", { href: motion.downloads.gif, download: "", text: "GIF" }));
}

/** One motion: player, length, describe button, downloads. */
export function motionCard(motion, title) {
  const captions = h("div", { class: "demo-card-captions" });
  const videos = h("span", { class: "demo-videos" });
  if (motion.previews.mp4 && motion.previews.gif) videos.append(videoLinks(motion));
  else videos.append(h("button", { type: "button", class: "link", text: "Render MP4/GIF",
    on: { click: () => renderVideo(motion, videos) } }));
  const card = h("article", { class: "demo-card card", "data-clip": motion.uid },
    h("h3", { class: "demo-card-title", text: title }),
    player(motion),
    h("p", { class: "demo-length muted", text: `${motion.duration_s.toFixed(1)} s · ${motion.n_frames} frames at ${motion.fps} fps` }),
    h("p", {}, h("button", { type: "button", class: "secondary demo-describe", text: "Describe this motion",
      on: { click: () => describeInto(captions, { method: "POST", json: { clip: motion.uid } }) } })),
    captions,
    h("p", { class: "demo-downloads" }, "Download: ",
      h("a", { href: motion.downloads.npy, download: "", text: ".npy joints" }), " · ",
      h("a", { href: motion.downloads.features, download: "", text: "263-dim features" }), " · ",
      h("a", { href: motion.downloads.bvh, download: "", text: "BVH" }), " · ", videos));
  return card;
}

/** A finished request's results into `target` (cards side by side per prompt, or captions). */
export function renderResult(target, data) {
  target.replaceChildren();
  if (data.status !== "done") return;
  const link = new URL(data.url, location.href).href;
  target.append(h("p", { class: "demo-permalink" }, "Permanent link to this result: ",
    h("a", { href: data.url, text: link })));
  if (data.kind === "generate") {
    for (const t of data.texts) {
      const row = h("div", { class: "demo-row" });
      target.append(h("section", { class: "demo-prompt" }, h("h2", { class: "demo-prompt-text", text: `“${t.text}”` }),
        t.error ? h("p", { class: "msg msg-error", role: "alert", text: t.error }) : null, row));
      t.motions.forEach((m, i) => row.append(motionCard(m, t.motions.length > 1 ? `Sample ${i + 1}` : "Motion")));
    }
  } else if (data.kind === "describe") {
    const card = h("article", { class: "card demo-card" });
    if (data.source) card.append(player(data.source));
    card.append(captionsList(data.captions));
    target.append(card);
  }
  mountPlayers(target);
}

async function submit(form, statusBox, results, payload) {
  const button = form.querySelector("button[type=submit]");
  button.disabled = true;
  statusBox.hidden = false;
  statusBox.replaceChildren(h("p", { class: "demo-state", text: "Sending…" }));
  try {
    const { status, data } = await api(form.action, payload);
    if (status >= 400 || status === 0) return showStatus(statusBox, null, data.error);
    const done = await follow(data, (d) => showStatus(statusBox, d));
    renderResult(results, done);
    if (done.status === "done") {
      history.replaceState(null, "", `#${done.uid}`);
      revealResult(results); // a new result lands below the form: bring it into view
    }
  } finally {
    button.disabled = false;
  }
}

function generatePayload(form) {
  const fd = new FormData(form);
  const texts = fd.getAll("texts").map(String).filter((t) => t.trim());
  const json = { samples: fd.get("samples") || 1, top_k: fd.get("top_k"), temperature: fd.get("temperature"),
    seed: fd.get("seed"), checkpoint: fd.get("checkpoint") || "" };
  if (texts.length) json.texts = texts;
  else json.text = String(fd.get("text") || "");
  return { method: "POST", json };
}

function setUpGenerate(form) {
  const statusBox = document.getElementById(form.dataset.status);
  const results = document.getElementById(form.dataset.results);
  const prompt = form.querySelector("textarea[name=text]");
  const counter = form.querySelector(".demo-count");
  const count = prompt && counter ? attachCounter(prompt, counter, form.querySelector(".demo-count-live")) : () => {};
  count();
  for (const b of document.querySelectorAll("button.demo-example")) {
    b.addEventListener("click", () => { prompt.value = b.textContent; count(); prompt.focus(); });
  }
  form.querySelector(".demo-new-seed")?.addEventListener("click", () => {
    form.elements.seed.value = String(Math.floor(Math.random() * 1e6));
  });
  prompt?.addEventListener("keydown", (e) => {
    if (e.key === "Enter" && (e.ctrlKey || e.metaKey)) { e.preventDefault(); form.requestSubmit(); }
  });
  form.addEventListener("submit", (e) => {
    e.preventDefault();
    submit(form, statusBox, results, generatePayload(form));
  });
}

function setUpDescribe() {
  const gal = document.getElementById("gallery-form");
  const out = document.getElementById("m2t-results");
  const box = document.getElementById("m2t-status");
  gal?.addEventListener("submit", (e) => {
    e.preventDefault();
    submit(gal, box, out, { method: "POST", json: { clip: gal.elements.clip.value } });
  });
  const up = document.getElementById("upload-form");
  up?.addEventListener("submit", (e) => {
    e.preventDefault();
    submit(up, box, out, { method: "POST", form: new FormData(up) });
  });
}

async function checkHealth() {
  const banner = document.getElementById("demo-health");
  if (!banner) return;
  const { status, data } = await api(demo.urls.health);
  if (status !== 200 || !data.workers_up) {
    banner.hidden = false;
    banner.textContent = data.message || data.error || "The model workers cannot be reached right now.";
    return;
  }
  for (const [kind, names] of Object.entries(data.checkpoints || {})) {
    const select = document.querySelector(`select[data-checkpoints=${kind}]`);
    if (!select || names.length < 2) continue;
    select.replaceChildren(...names.map((n) => h("option", { value: n, text: n })));
    select.closest(".demo-checkpoint").hidden = false;
  }
}

function start() {
  injectStyle(css);
  const config = document.getElementById("demo-config");
  demo = config ? JSON.parse(config.textContent) : { urls: {} };
  for (const form of document.querySelectorAll("form[data-generate]")) setUpGenerate(form);
  setUpDescribe();
  const saved = document.getElementById("demo-request");
  if (saved) {
    const results = document.getElementById("results");
    const box = document.getElementById("result-status");
    follow(JSON.parse(saved.textContent), (d) => showStatus(box, d)).then((d) => renderResult(results, d));
  }
  const reloadWhenDone = document.getElementById("reload-when-done");
  if (reloadWhenDone) {
    follow(JSON.parse(reloadWhenDone.textContent), (d) => showStatus(document.getElementById("result-status"), d))
      .then((d) => d.status === "done" && location.reload());
  }
  mountPlayers(document);
  checkHealth();
}

if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
else start();
installPageShortcuts();
