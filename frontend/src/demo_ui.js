// Small pieces of the visitor demo's page logic, kept apart from demo.js (which starts the page when imported)
// so that vitest can check them: the prompt's character counter and bringing a new result into view.

/** The counter under the prompt: its text, whether the prompt is over the limit, and what to announce. */
export function counterState(length, max) {
  const over = max > 0 && length > max;
  const text = `${length} / ${max} characters`;
  if (!over) return { over, text, warning: "" };
  const extra = length - max;
  return { over, text: `${text}: ${extra} over the limit`,
    warning: `The prompt is ${extra} character${extra === 1 ? "" : "s"} over the ${max}-character limit; only the first ${max} will be used.` };
}

/** Wire the counter: visible count, warning style and aria-invalid when over, one announcement when the prompt
 * crosses the limit (not one per keystroke). `live` is a visually hidden polite live region. */
export function attachCounter(prompt, counter, live) {
  let wasOver = false;
  const update = () => {
    const state = counterState(prompt.value.length, Number(prompt.dataset.max));
    counter.textContent = state.text;
    counter.classList.toggle("demo-count-over", state.over);
    if (state.over) prompt.setAttribute("aria-invalid", "true");
    else prompt.removeAttribute("aria-invalid");
    if (live && state.over !== wasOver) live.textContent = state.over ? state.warning : "The prompt is within the limit again.";
    wasOver = state.over;
    return state;
  };
  prompt.addEventListener("input", update);
  return update;
}

/** Scroll a result that just arrived into view when any of it lies outside the viewport: smoothly, or at once
 * under prefers-reduced-motion. Returns whether it scrolled. */
export function revealResult(el, win = globalThis.window) {
  if (!el || !win) return false;
  const r = el.getBoundingClientRect();
  const height = win.innerHeight || 0;
  if (r.top >= 0 && r.bottom <= height) return false;
  if (r.top >= 0 && r.top < height * 0.25) return false; // already starts near the top: taller than the screen
  const reduce = win.matchMedia?.("(prefers-reduced-motion: reduce)").matches;
  el.scrollIntoView({ behavior: reduce ? "auto" : "smooth", block: "start" });
  return true;
}
