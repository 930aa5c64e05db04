// The ranking widget. The text field `ranking` (comma list, most -> least preferred) stays the source
// of truth, as in the original AMT form: dragging and keyboard moves only fill it, typing in it
// reorders the list, and the hidden `events` field carries what the rater did.
import { pageRecorder } from "./events.js";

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

export class RankingWidget {
  constructor(form, recorder = pageRecorder()) {
    this.form = form;
    this.recorder = recorder;
    this.n = Number(form.dataset.n) || form.querySelectorAll("li[data-index]").length;
    this.items = [...form.querySelectorAll("li[data-index]")];
    this.list = this.items[0]?.parentElement;
    this.field = form.querySelector('input[name="ranking"]');
    this.eventsField = form.querySelector('input[name="events"]');
    this.status = document.createElement("p");
    this.status.className = "rk-status";
    this.status.setAttribute("aria-live", "polite");
    // One error region under the field: the server's (#ranking-errors, kept until the rater edits) or ours.
    this.errors = form.querySelector("#ranking-errors");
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
    for (const li of this.items) {
      li.tabIndex = 0;
      li.classList.add("rk-item");
      li.setAttribute("aria-roledescription", "sortable item");
      li.addEventListener("keydown", (e) => this.onKey(e, li));
      li.addEventListener("pointerdown", (e) => this.onPointerDown(e, li));
      // motion ranking: point at the motion this item stands for
      for (const [on, off] of [["focus", "blur"], ["pointerenter", "pointerleave"]]) {
        li.addEventListener(on, () => this.highlight(li.dataset.index, true));
        li.addEventListener(off, () => this.highlight(li.dataset.index, false));
      }
    }
    this.field?.addEventListener("input", () => this.onTyped());
    form.addEventListener("submit", () => this.writeEvents());
    form.addEventListener("formdata", (e) => e.formData.set("events", JSON.stringify(this.recorder)));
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
      li.dataset.rank = ordinal(i);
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
    e.preventDefault();
    li.focus();
    li.classList.add("rk-dragging");
    // listen on the document: moving the item in the DOM would drop a pointer capture on it
    const doc = li.ownerDocument;
    const start = this.order().join(",");
    const onMove = (ev) => {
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
    const onUp = () => {
      doc.removeEventListener("pointermove", onMove);
      doc.removeEventListener("pointerup", onUp);
      doc.removeEventListener("pointercancel", onUp);
      li.classList.remove("rk-dragging");
      if (this.order().join(",") !== start) this.commit("drag");
    };
    doc.addEventListener("pointermove", onMove);
    doc.addEventListener("pointerup", onUp);
    doc.addEventListener("pointercancel", onUp);
  }
}
