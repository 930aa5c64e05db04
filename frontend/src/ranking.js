// The ranking widget. The text field `ranking` (comma list, most -> least preferred) stays the source
// of truth, as in the original AMT form: dragging and keyboard moves only fill it, typing in it
// reorders the list, and the hidden `events` field carries what the rater did.
import { pageRecorder } from "./events.js";
import { postAnswer, REFUSED } from "./task_post.js";

// The one grammar of a ranking, shared with the server (backend/raters/ranking.py) through the table
// frontend/tests/fixtures/ranking_cases.json: commas, semicolons or spaces separate the numbers (a run counts
// as one); the problems are the server's sentences, in the server's order.
const SEPARATORS = /[,;\uff0c\uff1b\u3001 \t\r\n\u00a0\u3000]+/;
export const MAX_INPUT_CHARS = 200;

export function exampleRanking(n) {
  if (n < 3) return [...Array(n).keys()].reverse().join(",");
  return [2, 1, ...Array.from({ length: n - 3 }, (_, i) => i + 3), 0].join(",");
}

function names(numbers) {
  return numbers.length === 1 ? String(numbers[0]) : `${numbers.slice(0, -1).join(", ")} and ${numbers.at(-1)}`;
}

/** "2, 0;1" -> {order: [2,0,1], errors: []} for indices 0..n-1; every problem is named. */
export function parseRanking(text, n) {
  const span = `0–${n - 1}`;
  text = String(text ?? "");
  if (text.length > MAX_INPUT_CHARS) {
    return { order: null, errors: [`The answer is ${text.length} characters long; enter just the ${n} numbers ${span}.`] };
  }
  const tokens = text.split(SEPARATORS).filter(Boolean);
  if (tokens.length === 0) {
    return { order: null, errors: [`Please enter your ranking: the numbers ${span}, most preferred first (e.g. ${exampleRanking(n)}).`] };
  }
  const errors = [];
  const order = [];
  for (const tok of tokens) {
    if (/^[0-9]+$/.test(tok)) order.push(Number(tok));
    else errors.push(`'${[...tok].length <= 20 ? tok : [...tok].slice(0, 20).join("") + "…"}' is not a number.`);
  }
  const seen = new Map();
  for (const k of order) seen.set(k, (seen.get(k) ?? 0) + 1);
  const keys = [...seen.keys()].sort((a, b) => a - b);
  for (const k of keys) if (k >= n) errors.push(`${k} is not one of ${span}.`);
  for (const k of keys) {
    const c = seen.get(k);
    if (k < n && c > 1) errors.push(`${k} is listed ${c === 2 ? "twice" : `${c} times`}.`);
  }
  const missing = [];
  for (let k = 0; k < n; k++) if (!seen.has(k)) missing.push(k);
  if (missing.length) errors.push(`${names(missing)} ${missing.length === 1 ? "is" : "are"} missing.`);
  return errors.length ? { order: null, errors } : { order, errors };
}

export function formatRanking(order) {
  return order.join(",");
}

const ORDINAL = ["1st", "2nd", "3rd"];
const ordinal = (i) => ORDINAL[i] ?? `${i + 1}th`;

// Touch: a finger on a card scrolls the page; it drags from the card's handle at once, or anywhere on the card
// after resting LONG_PRESS_MS within LONG_PRESS_SLOP px (under Chrome's ~500 ms context-menu press).
export const LONG_PRESS_MS = 400;
export const LONG_PRESS_SLOP = 8;
// Outcomes of a POST that leave the rater on the task: the server's problems are shown in place.

/** The countdown line of a study with show_submit_countdown (msLeft: until Submit counts). */
export function countdownText(msLeft, minSeconds) {
  if (msLeft <= 0) return "You can submit now.";
  const s = Math.ceil(msLeft / 1000);
  return `This study needs at least ${minSeconds} seconds per task: you can submit in ${s} second${s === 1 ? "" : "s"}.`;
}

export class RankingWidget {
  /** `root`: the element holding this ranking's list and field (the form, or one `[data-ranking-block]` of a
   * per-criterion study, whose field is `ranking-<key>`); only the `primary` widget of a form submits it. */
  constructor(form, recorder = pageRecorder(), { now = () => performance.now(), fetch: fetchFn, navigate, root = form,
    primary = true } = {}) {
    this.form = form;
    this.recorder = recorder;
    this.now = now;
    this.fetch = fetchFn ?? ((...args) => globalThis.fetch(...args));
    this.navigate = navigate ?? ((url) => form.ownerDocument.location.assign(url));
    this.n = Number(form.dataset.n) || root.querySelectorAll("li[data-index]").length;
    this.items = [...root.querySelectorAll("li[data-index]")];
    this.list = this.items[0]?.parentElement;
    this.field = root.querySelector('input[name="ranking"], input[name^="ranking-"]');
    this.eventsField = form.querySelector('input[name="events"]');
    this.status = document.createElement("p");
    this.status.className = "rk-status";
    this.status.setAttribute("aria-live", "polite");
    // One error region under the field: the server's (#ranking-errors, kept until the rater edits) or ours.
    this.errors = root === form ? form.querySelector("#ranking-errors") : root.querySelector(".ranking-errors");
    if (!this.errors) {
      this.errors = document.createElement("div");
      this.errors.id = "ranking-errors";
      this.errors.className = "errorlist ranking-errors";
      this.errors.setAttribute("aria-live", "polite");
      this.field?.after(this.errors);
    }
    const serverErrors = Number(this.errors.dataset.serverErrors) > 0;
    this.list?.after(this.status);
    this.list?.classList.add("rk-list");
    this.grabbed = null;
    this.drag = null;
    // Places (1st, 2nd, …) are shown only once the rater has placed a candidate (or the page came back with one).
    this.placed = false;
    for (const li of this.items) {
      li.tabIndex = 0;
      li.classList.add("rk-item");
      li.setAttribute("aria-roledescription", "sortable item");
      if (!li.querySelector(".rk-handle")) {
        const handle = li.ownerDocument.createElement("span");
        handle.className = "rk-handle";
        handle.title = "Drag to move";
        handle.setAttribute("aria-hidden", "true");
        li.append(handle);
      }
      li.addEventListener("keydown", (e) => this.onKey(e, li));
      li.addEventListener("pointerdown", (e) => this.onPointerDown(e, li));
      // Registered up front and not passive, so that once a long press has started a drag the finger's moves
      // can be kept from scrolling the page (Chrome decides at touchstart whether touchmove may be cancelled).
      li.addEventListener("touchmove", (e) => { if (this.drag?.touch && e.cancelable) e.preventDefault(); }, { passive: false });
      li.addEventListener("contextmenu", (e) => { if (this.drag || this.press) e.preventDefault(); });
      // motion ranking: point at the motion this item stands for
      for (const [on, off] of [["focus", "blur"], ["pointerenter", "pointerleave"]]) {
        li.addEventListener(on, () => this.highlight(li.dataset.index, true));
        li.addEventListener(off, () => this.highlight(li.dataset.index, false));
      }
    }
    this.field?.addEventListener("input", () => this.onTyped());
    this.submitButton = form.querySelector('button[type="submit"], input[type="submit"]');
    this.fetchSubmit = form.hasAttribute("data-submit-fetch") && (!!fetchFn || typeof globalThis.fetch === "function");
    this.sending = false;
    if (primary) {
      form.addEventListener("submit", (e) => this.onSubmit(e));
      form.addEventListener("formdata", (e) => e.formData.set("events", JSON.stringify(this.recorder)));
    }
    let pending = null;
    recorder.onChange(() => {
      pending ??= setTimeout(() => {
        pending = null;
        this.writeEvents();
      }, 150);
    });
    if (this.field?.value.trim() && !serverErrors) this.onTyped(false);
    else if (serverErrors) this.reorderFrom(this.field.value);
    this.renumber();
    this.writeEvents();
    if (primary) this.startCountdown(form.querySelector("[data-wait-ms]"));
    if (serverErrors && this.field) {
      // A refused ranking: the field (described by the errors) gets the focus, in view.
      this.field.focus({ preventScroll: true });
      this.field.scrollIntoView({ block: "center" });
    }
  }

  /** Put the list in the typed order when it is a valid ranking; returns the parse. */
  reorderFrom(text) {
    const parsed = parseRanking(text, this.n);
    if (parsed.order) {
      for (const k of parsed.order) this.list.appendChild(this.items.find((li) => Number(li.dataset.index) === k));
      this.placed = true;
      this.renumber();
    }
    return parsed;
  }

  showErrors(errors) {
    if (!errors.length) {
      this.errors.replaceChildren();
      this.field?.removeAttribute("aria-invalid");
      return;
    }
    const p = document.createElement("p");
    p.textContent = errors.join(" ");
    this.errors.replaceChildren(p);
    this.field?.setAttribute("aria-invalid", "true");
  }

  highlight(index, on) {
    const doc = this.form.ownerDocument;
    for (const p of doc.querySelectorAll(`.motion-grid .motion-player[data-label="${CSS.escape(index)}"]`)) {
      p.classList.toggle("mp-highlight", on);
    }
  }

  order() {
    return [...this.list.querySelectorAll(":scope > li[data-index]")].map((li) => Number(li.dataset.index));
  }

  renumber() {
    this.list?.querySelectorAll(":scope > li[data-index]").forEach((li, i) => {
      if (this.placed) li.dataset.rank = ordinal(i);
      else delete li.dataset.rank;
    });
  }

  writeEvents() {
    if (this.eventsField) this.eventsField.value = JSON.stringify(this.recorder);
  }

  /** The list changed by drag or keyboard: fill the field from it. */
  commit(input) {
    const value = formatRanking(this.order());
    if (this.field) {
      this.field.value = value;
      this.field.dispatchEvent(new Event("change", { bubbles: true }));
    }
    this.showErrors([]);
    this.placed = true;
    this.renumber();
    this.recorder.rankingChanged(input, value);
    this.writeEvents();
  }

  /** The rater typed in the field: reorder the list to match once it is a valid ranking. */
  onTyped(record = true) {
    const { errors } = this.reorderFrom(this.field.value);
    this.showErrors(errors);
    if (record) this.recorder.rankingChanged("typed", this.field.value);
    this.writeEvents();
  }

  move(li, delta) {
    const siblings = [...this.list.querySelectorAll(":scope > li[data-index]")];
    const i = siblings.indexOf(li);
    const j = Math.min(Math.max(i + delta, 0), siblings.length - 1);
    if (i === j) return false;
    if (delta < 0) this.list.insertBefore(li, siblings[j]);
    else this.list.insertBefore(li, siblings[j].nextSibling);
    li.focus();
    this.status.textContent = `Item ${li.dataset.index} moved to position ${j + 1} of ${siblings.length}.`;
    return true;
  }

  onKey(e, li) {
    const up = e.key === "ArrowUp";
    const down = e.key === "ArrowDown";
    if (e.key === " " || e.key === "Enter") {
      e.preventDefault();
      this.setGrabbed(this.grabbed === li ? null : li);
    } else if (e.key === "Escape" && this.grabbed) {
      this.setGrabbed(null);
    } else if (up || down) {
      e.preventDefault();
      if (this.grabbed === li || e.altKey) {
        if (this.move(li, up ? -1 : 1)) this.commit("keyboard");
      } else {
        const next = up ? li.previousElementSibling : li.nextElementSibling;
        next?.focus();
      }
    } else if (e.key === "Home" || e.key === "End") {
      e.preventDefault();
      if (this.grabbed === li && this.move(li, e.key === "Home" ? -this.n : this.n)) this.commit("keyboard");
    }
  }

  setGrabbed(li) {
    // The picked-up state is a class for the eye and the live status line for screen readers (a list item
    // may not carry aria-pressed).
    this.grabbed?.classList.remove("rk-grabbed");
    this.grabbed = li;
    if (li) {
      li.classList.add("rk-grabbed");
      this.status.textContent = `Item ${li.dataset.index} picked up: use the arrow keys to move it, Space to drop it.`;
    } else {
      this.status.textContent = "Dropped.";
    }
    this.list.classList.toggle("rk-grabbing", !!li);
  }

  onPointerDown(e, li) {
    if (e.button !== 0 || e.target.closest("a, button, input, select, textarea, video")) return;
    if (this.drag || this.press) return;
    if (e.pointerType === "touch" && !e.target.closest(".rk-handle")) {
      this.awaitLongPress(e, li); // the page may be scrolling: a drag only after the finger rests
      return;
    }
    e.preventDefault();
    this.startDrag(li, { touch: e.pointerType === "touch", pointerId: e.pointerId });
  }

  /** A finger down on a card (not on its handle): drag after LONG_PRESS_MS at rest; moving first scrolls. */
  awaitLongPress(e, li) {
    const doc = li.ownerDocument;
    const x0 = e.clientX, y0 = e.clientY, id = e.pointerId;
    const end = () => {
      clearTimeout(this.press.timer);
      doc.removeEventListener("pointermove", onMove);
      doc.removeEventListener("pointerup", end);
      doc.removeEventListener("pointercancel", end);
      li.classList.remove("rk-pressing");
      this.press = null;
    };
    const onMove = (ev) => {
      if (ev.pointerId === id && Math.hypot(ev.clientX - x0, ev.clientY - y0) > LONG_PRESS_SLOP) end();
    };
    li.classList.add("rk-pressing");
    this.press = {
      timer: setTimeout(() => {
        end();
        this.startDrag(li, { touch: true, pointerId: id });
        globalThis.navigator?.vibrate?.(15);
      }, LONG_PRESS_MS),
    };
    doc.addEventListener("pointermove", onMove);
    doc.addEventListener("pointerup", end);
    doc.addEventListener("pointercancel", end);
  }

  startDrag(li, { touch = false, pointerId = undefined } = {}) {
    li.focus({ preventScroll: true });
    li.classList.add("rk-dragging");
    // listen on the document: moving the item in the DOM would drop a pointer capture on it
    const doc = li.ownerDocument;
    const start = this.order().join(",");
    const mine = (ev) => pointerId === undefined || ev.pointerId === undefined || ev.pointerId === pointerId;
    const onMove = (ev) => {
      if (!mine(ev)) return;
      const others = [...this.list.querySelectorAll(":scope > li[data-index]")].filter((x) => x !== li);
      const before = others.find((x) => {
        const r = x.getBoundingClientRect();
        return ev.clientY < r.top + r.height / 2;
      });
      if (before) {
        if (li.nextElementSibling !== before) this.list.insertBefore(li, before);
      } else if (this.list.lastElementChild !== li) {
        this.list.appendChild(li);
      }
    };
    const onUp = (ev) => {
      if (!mine(ev)) return;
      doc.removeEventListener("pointermove", onMove);
      doc.removeEventListener("pointerup", onUp);
      doc.removeEventListener("pointercancel", onUp);
      li.classList.remove("rk-dragging");
      this.drag = null;
      if (this.order().join(",") !== start) this.commit("drag");
    };
    this.drag = { li, touch };
    doc.addEventListener("pointermove", onMove);
    doc.addEventListener("pointerup", onUp);
    doc.addEventListener("pointercancel", onUp);
  }

  // ---- submitting

  onSubmit(e) {
    this.writeEvents();
    if (this.waiting()) {
      // The study shows when Submit becomes possible: not yet.
      e.preventDefault();
      this.status.textContent = countdownText(this.readyAt - this.now(), this.minSeconds);
      return;
    }
    if (!this.fetchSubmit) return;
    e.preventDefault();
    this.send();
  }

  /** POST the form with fetch. A refusal is shown in place (the player plays on, the page stays where the rater
   * is); any other outcome opens the next page, which carries the server's message. Without a usable answer
   * the plain form is posted instead. */
  async send() {
    if (this.sending) return;
    this.sending = true;
    const data = await postAnswer(this.form, this.fetch);
    this.sending = false;
    if (!data?.outcome) {
      HTMLFormElement.prototype.submit.call(this.form); // the no-JavaScript path: the server answers with a page
      return;
    }
    if (REFUSED.has(data.outcome)) {
      this.showRefusal(data.problems || []);
      if (data.wait_seconds) this.startCountdown(this.form.querySelector("[data-wait-ms]"), data.wait_seconds * 1000);
      return;
    }
    this.navigate(data.next);
  }

  /** The server's problems under the field, as the refused page shows them: read once with the focused field. */
  showRefusal(problems) {
    const doc = this.form.ownerDocument;
    const lead = doc.createElement("p");
    const strong = doc.createElement("strong");
    strong.textContent = "Your answer was not saved:";
    lead.append(strong);
    const ul = doc.createElement("ul");
    for (const p of problems) {
      const li = doc.createElement("li");
      li.textContent = p;
      ul.append(li);
    }
    // Quiet while filling it: the focused field's description reads it, once.
    this.errors.setAttribute("aria-live", "off");
    this.errors.replaceChildren(lead, ul);
    this.errors.dataset.serverErrors = String(problems.length);
    if (this.field) {
      this.field.setAttribute("aria-invalid", "true");
      const described = (this.field.getAttribute("aria-describedby") || "").split(/\s+/).filter((x) => x && x !== "ranking-errors");
      this.field.setAttribute("aria-describedby", ["ranking-errors", ...described].join(" "));
      this.field.focus({ preventScroll: true });
      const r = this.field.getBoundingClientRect();
      const below = this.errors.getBoundingClientRect().bottom;
      const h = doc.defaultView?.innerHeight ?? 0;
      if (h && (r.top < 0 || below > h)) this.field.scrollIntoView({ block: "nearest" });
    }
    if (!doc.title.startsWith("Not saved: ")) doc.title = `Not saved: ${doc.title}`;
    setTimeout(() => this.errors.setAttribute("aria-live", "polite"), 0);
  }

  // ---- the optional countdown to the minimum time

  waiting() {
    return this.readyAt !== undefined && this.now() < this.readyAt;
  }

  startCountdown(box, ms = Number(box?.dataset.waitMs)) {
    if (!box || !(ms >= 0)) return;
    clearTimeout(this.countdownTimer);
    this.countdownBox = box;
    this.minSeconds = Number(box.dataset.minSeconds);
    this.readyAt = this.now() + ms;
    const tick = () => {
      const left = this.readyAt - this.now();
      box.textContent = countdownText(left, this.minSeconds);
      if (left > 0) {
        this.submitButton?.setAttribute("aria-disabled", "true");
        this.countdownTimer = setTimeout(tick, left % 1000 || 1000);
      } else if (this.submitButton?.hasAttribute("aria-disabled")) {
        this.submitButton.removeAttribute("aria-disabled");
        this.status.textContent = "You can submit now.";
      }
    };
    tick();
  }
}
