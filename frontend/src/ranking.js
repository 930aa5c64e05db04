// The ranking widget. The text field `ranking` (comma list, most -> least preferred) stays the source
// of truth, as in the original AMT form: dragging and keyboard moves only fill it, typing in it
// reorders the list, and the hidden `events` field carries what the rater did.
import { pageRecorder } from "./events.js";

/** "2, 0,1" -> {order: [2,0,1], errors: []} for indices 0..n-1; every problem is named. */
export function parseRanking(text, n) {
  const tokens = String(text ?? "").split(/[\s,;]+/).filter(Boolean);
  const errors = [];
  const order = [];
  const seen = new Map();
  if (tokens.length === 0) return { order: null, errors: [`Enter all ${n} numbers, most preferred first.`] };
  for (const tok of tokens) {
    if (!/^\d+$/.test(tok)) {
      errors.push(`"${tok}" is not a number`);
      continue;
    }
    const k = Number(tok);
    if (k >= n) {
      errors.push(`${k} is not one of 0–${n - 1}`);
      continue;
    }
    seen.set(k, (seen.get(k) ?? 0) + 1);
    if (seen.get(k) === 2) errors.push(`${k} is listed twice`);
    order.push(k);
  }
  const missing = [];
  for (let k = 0; k < n; k++) if (!seen.has(k)) missing.push(k);
  if (missing.length === 1) errors.push(`${missing[0]} is missing`);
  else if (missing.length > 1) errors.push(`${missing.join(", ")} are missing`);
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
    this.errors = document.createElement("p");
    this.errors.className = "rk-errors";
    this.errors.setAttribute("role", "alert");
    if (this.field) this.field.after(this.errors);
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
    if (this.field?.value.trim()) this.onTyped(false); // e.g. the page was re-shown with an error
    this.renumber();
    this.writeEvents();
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
    this.errors.textContent = "";
    this.renumber();
    this.recorder.rankingChanged(input, value);
    this.writeEvents();
  }

  /** The rater typed in the field: reorder the list to match once it is a valid ranking. */
  onTyped(record = true) {
    const { order, errors } = parseRanking(this.field.value, this.n);
    if (order) {
      for (const k of order) this.list.appendChild(this.items.find((li) => Number(li.dataset.index) === k));
      this.renumber();
      this.errors.textContent = "";
    } else {
      this.errors.textContent = errors.join("; ") + ".";
    }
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
    if (this.grabbed) this.grabbed.setAttribute("aria-pressed", "false");
    this.grabbed = li;
    if (li) {
      li.setAttribute("aria-pressed", "true");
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
