// @vitest-environment happy-dom
// The demo's prompt counter (a warning when over the limit, announced once) and a new result brought into view.
import { describe, expect, it, vi } from "vitest";
import { attachCounter, counterState, revealResult } from "../src/demo_ui.js";

describe("prompt counter", () => {
  it("counts, and says how far over the limit a prompt is", () => {
    expect(counterState(12, 300)).toEqual({ over: false, text: "12 / 300 characters", warning: "" });
    const over = counterState(2000, 300);
    expect(over.over).toBe(true);
    expect(over.text).toBe("2000 / 300 characters: 1700 over the limit");
    expect(over.warning).toContain("1700 characters over the 300-character limit");
  });

  it("styles the counter as a warning, marks the field invalid, and announces crossing the limit once", () => {
    document.body.innerHTML = `<textarea data-max="10"></textarea><span class="demo-count"></span><span class="live"></span>`;
    const [prompt, counter, live] = document.body.children;
    attachCounter(prompt, counter, live);
    const type = (v) => { prompt.value = v; prompt.dispatchEvent(new Event("input")); };
    type("short");
    expect(counter.classList.contains("demo-count-over")).toBe(false);
    expect(live.textContent).toBe("");
    type("much too long a prompt");
    expect(counter.classList.contains("demo-count-over")).toBe(true);
    expect(prompt.getAttribute("aria-invalid")).toBe("true");
    expect(live.textContent).toContain("over the 10-character limit");
    live.textContent = "";
    type("much too long a prompt, longer");
    expect(live.textContent).toBe(""); // not once per keystroke
    type("ok");
    expect(counter.classList.contains("demo-count-over")).toBe(false);
    expect(prompt.hasAttribute("aria-invalid")).toBe(false);
    expect(live.textContent).toBe("The prompt is within the limit again.");
  });
});

describe("revealResult", () => {
  const win = (reduce) => ({ innerHeight: 800, matchMedia: () => ({ matches: reduce }) });
  const el = (top, bottom) => ({ getBoundingClientRect: () => ({ top, bottom }), scrollIntoView: vi.fn() });

  it("scrolls a result below the fold into view, smoothly", () => {
    const r = el(760, 1400);
    expect(revealResult(r, win(false))).toBe(true);
    expect(r.scrollIntoView).toHaveBeenCalledWith({ behavior: "smooth", block: "start" });
  });

  it("jumps without animation under prefers-reduced-motion", () => {
    const r = el(900, 1400);
    revealResult(r, win(true));
    expect(r.scrollIntoView).toHaveBeenCalledWith({ behavior: "auto", block: "start" });
  });

  it("leaves a result that is already in view", () => {
    const r = el(100, 700);
    expect(revealResult(r, win(false))).toBe(false);
    expect(r.scrollIntoView).not.toHaveBeenCalled();
  });
});
