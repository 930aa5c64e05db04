// The choice widget of the pairwise and best-of-N protocols (backend/raters/templates/raters/choice_task.html).
// The form is plain radio groups, one per question (criterion), that work without JavaScript; this adds the
// keys A–D / 1–4 inside a question, the check that every question is answered before Submit (the server's
// sentences, backend/raters/answers.py), the pointer from a choice to its player, the events record, and the
// fetch submission that keeps the page (and the players) where they are when the server refuses an answer.
// Touch: a radio changes only on a tap (a click), never on a swipe, so scrolling cannot choose.
import { pageRecorder } from "./events.js";
import { postAnswer, REFUSED } from "./task_post.js";
import { countdownText } from "./ranking.js";

const KEYS = "abcd";

/** "A or B" / "A, B, C or D" (the server's options() wording). */
export function listWords(words) {
  return words.length === 1 ? words[0] : `${words.slice(0, -1).join(", ")} or ${words.at(-1)}`;
}

/** The display index a key chooses among n shown candidates (a–d, A–D, 1–4), or null. */
export function keyToIndex(key, n) {
  if (typeof key !== "string" || key.length !== 1) return null;
  let k = KEYS.indexOf(key.toLowerCase());
  if (k < 0 && key >= "1" && key <= "4") k = Number(key) - 1;
  return k >= 0 && k < n ? k : null;
}

/** The sentence for an unanswered question, as the server words it. */
export function missingText(question, picks, verdicts, several) {
  const text = `Please choose ${listWords(picks)}, ${verdicts.map((v) => `“${v}”`).join(" or ")}.`;
  return several ? `“${question}”: ${text}` : text;
}

export class ChoiceWidget {
  constructor(form, recorder = pageRecorder(), { now = () => performance.now(), fetch: fetchFn, navigate } = {}) {
    this.form = form;
    this.recorder = recorder;
    this.now = now;
    this.fetch = fetchFn ?? ((...args) => globalThis.fetch(...args));
    this.navigate = navigate ?? ((url) => form.ownerDocument.location.assign(url));
    this.n = Number(form.dataset.n);
    this.questions = [...form.querySelectorAll("fieldset[data-question]")];
    this.eventsField = form.querySelector('input[name="events"]');
    this.errors = form.querySelector("#ranking-errors");
    this.submitButton = form.querySelector('button[type="submit"]');
    this.fetchSubmit = form.hasAttribute("data-submit-fetch") && (!!fetchFn || typeof globalThis.fetch === "function");
    this.sending = false;
    for (const q of this.questions) {
      q.addEventListener("change", (e) => this.onChange(q, e.target));
      q.addEventListener("keydown", (e) => this.onKey(q, e));
      for (const option of q.querySelectorAll(".choice-pick")) {
        const label = option.dataset.label;
        for (const [on, off] of [["focusin", "focusout"], ["pointerenter", "pointerleave"]]) {
          option.addEventListener(on, () => this.highlight(label, true));
          option.addEventListener(off, () => this.highlight(label, false));
        }
      }
    }
    form.addEventListener("submit", (e) => this.onSubmit(e));
    form.addEventListener("formdata", (e) => e.formData.set("events", JSON.stringify(this.recorder)));
    recorder.onChange(() => this.writeEvents());
    this.writeEvents();
    this.startCountdown(form.querySelector("[data-wait-ms]"));
    if (Number(this.errors?.dataset.serverErrors) > 0) this.focusFirst(this.questions.find((q) => !this.value(q)));
  }

  value(q) {
    return q.querySelector("input[type=radio]:checked")?.value ?? "";
  }

  radios(q) {
    return [...q.querySelectorAll("input[type=radio]")];
  }

  onChange(q, input) {
    if (!input?.matches?.("input[type=radio]")) return;
    q.classList.add("answered");
    q.classList.remove("missing");
    this.recorder.rankingChanged("choice", `${q.dataset.question}=${input.value}`);
    this.writeEvents();
    if (this.questions.every((x) => this.value(x))) this.showErrors([]);
  }

  /** A–D or 1–4 inside a question chooses that candidate (focus moves to it, as a click would). */
  onKey(q, e) {
    if (e.defaultPrevented || e.ctrlKey || e.metaKey || e.altKey) return;
    const k = keyToIndex(e.key, this.n);
    if (k === null) return;
    const radio = q.querySelector(`.choice-pick input[value="${k}"]`);
    if (!radio) return;
    e.preventDefault();
    radio.focus();
    if (!radio.checked) radio.click();
  }

  highlight(label, on) {
    for (const p of this.form.ownerDocument.querySelectorAll(`.motion-grid .motion-player[data-label="${CSS.escape(label)}"]`)) {
      p.classList.toggle("mp-highlight", on);
    }
  }

  writeEvents() {
    if (this.eventsField) this.eventsField.value = JSON.stringify(this.recorder);
  }

  /** The questions not yet answered, each with the server's sentence. */
  missing() {
    const several = this.questions.length > 1;
    return this.questions.filter((q) => !this.value(q)).map((q) => {
      const picks = [...q.querySelectorAll(".choice-pick")].map((o) => o.dataset.label);
      const verdicts = [...q.querySelectorAll(".choice-verdict .choice-text")].map((t) => t.textContent.trim());
      const question = q.querySelector("legend").textContent.replace(/^\d+\.\s*/, "").trim();
      return { q, text: missingText(question, picks, verdicts, several) };
    });
  }

  focusFirst(q) {
    if (!q) return;
    const target = q.querySelector("input:checked") ?? this.radios(q)[0];
    target?.focus({ preventScroll: true });
    q.scrollIntoView?.({ block: "nearest" });
  }

  showErrors(problems, lead = "") {
    const doc = this.form.ownerDocument;
    if (!problems.length) {
      this.errors.replaceChildren();
      this.errors.dataset.serverErrors = "0";
      return;
    }
    const parts = [];
    if (lead) {
      const p = doc.createElement("p");
      const strong = doc.createElement("strong");
      strong.textContent = lead;
      p.append(strong);
      parts.push(p);
    }
    const ul = doc.createElement("ul");
    for (const text of problems) {
      const li = doc.createElement("li");
      li.textContent = text;
      ul.append(li);
    }
    parts.push(ul);
    this.errors.replaceChildren(...parts);
  }

  onSubmit(e) {
    this.writeEvents();
    const missing = this.missing();
    if (missing.length) {
      e.preventDefault();
      for (const { q } of missing) q.classList.add("missing");
      this.showErrors(missing.map((m) => m.text), "Not sent yet:");
      this.focusFirst(missing[0].q);
      return;
    }
    if (this.waiting()) {
      e.preventDefault();
      this.showErrors([countdownText(this.readyAt - this.now(), this.minSeconds)]);
      return;
    }
    if (!this.fetchSubmit) return;
    e.preventDefault();
    this.send();
  }

  /** POST with fetch: a refusal is shown in place; any other outcome opens the next page (which carries the
   * server's message). Without a JSON answer the plain form is posted instead. */
  async send() {
    if (this.sending) return;
    this.sending = true;
    const data = await postAnswer(this.form, this.fetch);
    this.sending = false;
    if (!data?.outcome) {
      HTMLFormElement.prototype.submit.call(this.form);
      return;
    }
    if (REFUSED.has(data.outcome)) {
      this.showErrors(data.problems || [], "Your answer was not saved:");
      const doc = this.form.ownerDocument;
      if (!doc.title.startsWith("Not saved: ")) doc.title = `Not saved: ${doc.title}`;
      if (data.wait_seconds) this.startCountdown(this.form.querySelector("[data-wait-ms]"), data.wait_seconds * 1000);
      return;
    }
    this.navigate(data.next);
  }

  waiting() {
    return this.readyAt !== undefined && this.now() < this.readyAt;
  }

  startCountdown(box, ms = Number(box?.dataset.waitMs)) {
    if (!box || !(ms >= 0)) return;
    clearTimeout(this.countdownTimer);
    this.minSeconds = Number(box.dataset.minSeconds);
    this.readyAt = this.now() + ms;
    const tick = () => {
      const left = this.readyAt - this.now();
      box.textContent = countdownText(left, this.minSeconds);
      if (left > 0) {
        this.submitButton?.setAttribute("aria-disabled", "true");
        this.countdownTimer = setTimeout(tick, left % 1000 || 1000);
      } else {
        this.submitButton?.removeAttribute("aria-disabled");
      }
    };
    tick();
  }
}
