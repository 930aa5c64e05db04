// @vitest-environment happy-dom
// The ranking widget's behaviour from issue 18: places shown only once placed, touch drags only from the handle or
// a long press (a swipe scrolls), a refused ranking shown in place (fetch), the optional countdown to the minimum.
import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import { RankingWidget, LONG_PRESS_MS, countdownText } from "../src/ranking.js";
import { PlaybackRecorder } from "../src/events.js";

function buildForm({ n = 4, attrs = "", extra = "", options = {} } = {}) {
  document.body.innerHTML = `
    <form data-ranking-form data-n="${n}" ${attrs} action="/r/s/task/1/">
      <ol>${[...Array(n).keys()].map((k) => `<li data-index="${k}"><span class="text">candidate ${k}</span></li>`).join("")}</ol>
      <input type="text" id="ranking" name="ranking" value="" aria-describedby="ranking-help">
      <div class="errorlist ranking-errors" id="ranking-errors" aria-live="polite" data-server-errors="0"></div>
      <input type="hidden" name="events" value="">
      <p><button type="submit">Submit</button>${extra}</p>
    </form>`;
  const form = document.querySelector("form");
  // lay the items out 40 px apart, as a browser would
  document.querySelectorAll("li").forEach((el) => {
    el.getBoundingClientRect = () => {
      const i = [...el.parentElement.children].indexOf(el);
      return { top: i * 40, height: 40, bottom: i * 40 + 40, left: 0, right: 200, width: 200 };
    };
  });
  const widget = new RankingWidget(form, new PlaybackRecorder(() => 0), options);
  return { form, widget, field: form.querySelector("#ranking") };
}

const order = () => [...document.querySelectorAll("li[data-index]")].map((li) => Number(li.dataset.index));
const li = (k) => document.querySelector(`li[data-index="${k}"]`);
const ranks = () => [...document.querySelectorAll("li[data-index]")].map((x) => x.dataset.rank ?? null);
function pointer(el, type, y, extra = {}) {
  const ev = new PointerEvent(type, { bubbles: true, cancelable: true, button: 0, clientX: 20, clientY: y, pointerId: 7, ...extra });
  el.dispatchEvent(ev);
  return ev;
}
const touch = { pointerType: "touch" };

beforeEach(() => {
  document.body.innerHTML = "";
  document.title = "Task 1 of 3";
});
afterEach(() => vi.useRealTimers());

describe("places (1st, 2nd, …)", () => {
  it("are not shown before the rater has placed a candidate", () => {
    buildForm();
    expect(ranks()).toEqual([null, null, null, null]);
  });

  it("appear once a candidate is moved, and stay", () => {
    buildForm();
    const key = (el, k, extra = {}) => el.dispatchEvent(new KeyboardEvent("keydown", { key: k, bubbles: true, cancelable: true, ...extra }));
    key(li(2), "ArrowUp"); // only moves the focus: nothing placed yet
    expect(ranks()).toEqual([null, null, null, null]);
    key(li(2), "ArrowUp", { altKey: true });
    expect(order()).toEqual([0, 2, 1, 3]);
    expect(ranks()).toEqual(["1st", "2nd", "3rd", "4th"]);
  });

  it("appear for a valid typed ranking, not for a half-typed one", () => {
    const { field } = buildForm();
    field.value = "3,1";
    field.dispatchEvent(new Event("input"));
    expect(ranks()).toEqual([null, null, null, null]);
    field.value = "3,1,0,2";
    field.dispatchEvent(new Event("input"));
    expect(li(3).dataset.rank).toBe("1st");
  });
});

describe("touch: a swipe scrolls, the handle or a long press drags", () => {
  it("gives every card a drag handle, hidden from screen readers", () => {
    buildForm();
    for (const k of [0, 1, 2, 3]) {
      const handle = li(k).querySelector(".rk-handle");
      expect(handle).not.toBeNull();
      expect(handle.getAttribute("aria-hidden")).toBe("true");
    }
  });

  it("a finger moving over a card's text does not reorder it (the browser scrolls)", () => {
    const { field } = buildForm();
    const text = li(0).querySelector(".text");
    const down = pointer(text, "pointerdown", 10, touch);
    expect(down.defaultPrevented).toBe(false);
    pointer(text, "pointermove", 30, touch);
    pointer(text, "pointermove", 150, touch);
    pointer(text, "pointerup", 150, touch);
    expect(order()).toEqual([0, 1, 2, 3]);
    expect(field.value).toBe("");
    expect(ranks()).toEqual([null, null, null, null]);
  });

  it("a finger on the handle drags at once", () => {
    const { field } = buildForm();
    const handle = li(0).querySelector(".rk-handle");
    pointer(handle, "pointerdown", 10, touch);
    pointer(handle, "pointermove", 150, touch);
    pointer(handle, "pointerup", 150, touch);
    expect(order()).toEqual([1, 2, 3, 0]);
    expect(field.value).toBe("1,2,3,0");
  });

  it("a finger resting on a card drags after a long press, and its moves do not scroll the page", () => {
    vi.useFakeTimers();
    const { field } = buildForm();
    const text = li(0).querySelector(".text");
    pointer(text, "pointerdown", 10, touch);
    pointer(text, "pointermove", 13, touch); // within the slop: still pressing
    vi.advanceTimersByTime(LONG_PRESS_MS + 10);
    const move = new Event("touchmove", { bubbles: true, cancelable: true });
    text.dispatchEvent(move);
    expect(move.defaultPrevented).toBe(true);
    pointer(text, "pointermove", 150, touch);
    pointer(text, "pointerup", 150, touch);
    expect(field.value).toBe("1,2,3,0");
  });

  it("a press that moves before the long press ends is a scroll", () => {
    vi.useFakeTimers();
    const { field } = buildForm();
    const text = li(0).querySelector(".text");
    pointer(text, "pointerdown", 10, touch);
    pointer(text, "pointermove", 40, touch);
    vi.advanceTimersByTime(LONG_PRESS_MS + 10);
    const move = new Event("touchmove", { bubbles: true, cancelable: true });
    text.dispatchEvent(move);
    expect(move.defaultPrevented).toBe(false);
    pointer(text, "pointermove", 150, touch);
    pointer(text, "pointerup", 150, touch);
    expect(field.value).toBe("");
  });

  it("a mouse still drags from anywhere on the card", () => {
    const { field } = buildForm();
    pointer(li(0), "pointerdown", 10, { pointerType: "mouse" });
    pointer(li(0), "pointermove", 150, { pointerType: "mouse" });
    pointer(li(0), "pointerup", 150, { pointerType: "mouse" });
    expect(field.value).toBe("1,2,3,0");
  });
});

function jsonResponse(status, body) {
  return { status, headers: new Headers({ "Content-Type": "application/json" }), json: async () => body };
}

describe("submitting with fetch (data-submit-fetch)", () => {
  it("shows a refusal in place: no new page, the problems under the field, the field focused", async () => {
    const fetch = vi.fn(async () => jsonResponse(400, { outcome: "invalid", problems: ["3 is listed twice.", "0 is missing."], next: "/r/s/next/" }));
    const navigate = vi.fn();
    const { form, field } = buildForm({ attrs: "data-submit-fetch", options: { fetch, navigate } });
    field.value = "3,3,1,2";
    field.dispatchEvent(new Event("input"));
    form.dispatchEvent(new Event("submit", { cancelable: true }));
    await vi.waitFor(() => expect(document.querySelector("#ranking-errors li")).not.toBeNull());
    const [url, init] = fetch.mock.calls[0];
    expect(url).toContain("/r/s/task/1/");
    expect(init.method).toBe("POST");
    expect(init.headers).toMatchObject({ Accept: "application/json", "X-Ranking-Widget": "1" });
    expect(init.body.get("ranking")).toBe("3,3,1,2");
    expect(JSON.parse(init.body.get("events"))).toMatchObject({ touched: true, input: "typed" });
    expect(document.querySelector("#ranking-errors").textContent).toBe("Your answer was not saved:3 is listed twice.0 is missing.");
    expect(navigate).not.toHaveBeenCalled();
    expect(document.activeElement).toBe(field);
    expect(field.getAttribute("aria-invalid")).toBe("true");
    expect(field.getAttribute("aria-describedby").split(" ")[0]).toBe("ranking-errors");
    expect(field.value).toBe("3,3,1,2");
    expect(document.title).toBe("Not saved: Task 1 of 3");
  });

  it("opens the next page for any other outcome", async () => {
    const fetch = vi.fn(async () => jsonResponse(422, { outcome: "too_fast", problems: [], next: "/r/s/next/" }));
    const navigate = vi.fn();
    const { form, field } = buildForm({ attrs: "data-submit-fetch", options: { fetch, navigate } });
    field.value = "0,1,2,3";
    form.dispatchEvent(new Event("submit", { cancelable: true }));
    await vi.waitFor(() => expect(navigate).toHaveBeenCalledWith("/r/s/next/"));
  });

  it("falls back to the plain form post when the answer is not the server's JSON", async () => {
    const submit = vi.spyOn(HTMLFormElement.prototype, "submit").mockImplementation(() => {});
    const fetch = vi.fn(async () => ({ status: 403, headers: new Headers({ "Content-Type": "text/html" }) }));
    const { form } = buildForm({ attrs: "data-submit-fetch", options: { fetch, navigate: vi.fn() } });
    form.dispatchEvent(new Event("submit", { cancelable: true }));
    await vi.waitFor(() => expect(submit).toHaveBeenCalled());
    submit.mockRestore();
  });

  it("leaves the form alone without data-submit-fetch (the researcher's preview)", () => {
    const fetch = vi.fn();
    const { form } = buildForm({ options: { fetch } });
    const ev = new Event("submit", { cancelable: true });
    form.dispatchEvent(ev);
    expect(ev.defaultPrevented).toBe(false);
    expect(fetch).not.toHaveBeenCalled();
  });
});

describe("the optional countdown to the minimum time", () => {
  it("says when submitting becomes possible", () => {
    expect(countdownText(2500, 20)).toBe("This study needs at least 20 seconds per task: you can submit in 3 seconds.");
    expect(countdownText(900, 20)).toBe("This study needs at least 20 seconds per task: you can submit in 1 second.");
    expect(countdownText(0, 20)).toBe("You can submit now.");
  });

  it("holds Submit until the minimum has passed, then lets it through", async () => {
    vi.useFakeTimers();
    let t = 0;
    const fetch = vi.fn(async () => jsonResponse(200, { outcome: "accepted", next: "/r/s/next/" }));
    const { form } = buildForm({
      attrs: "data-submit-fetch", extra: '<span id="submit-wait" data-wait-ms="3000" data-min-seconds="20"></span>',
      options: { now: () => t, fetch, navigate: vi.fn() },
    });
    const button = form.querySelector("button");
    const box = form.querySelector("#submit-wait");
    expect(button.getAttribute("aria-disabled")).toBe("true");
    expect(box.textContent).toBe("This study needs at least 20 seconds per task: you can submit in 3 seconds.");
    const early = new Event("submit", { cancelable: true });
    form.dispatchEvent(early);
    expect(early.defaultPrevented).toBe(true);
    expect(fetch).not.toHaveBeenCalled();
    t = 1000;
    vi.advanceTimersByTime(1000);
    expect(box.textContent).toContain("in 2 seconds");
    t = 3000;
    vi.advanceTimersByTime(2000);
    expect(box.textContent).toBe("You can submit now.");
    expect(button.hasAttribute("aria-disabled")).toBe(false);
    form.dispatchEvent(new Event("submit", { cancelable: true }));
    expect(fetch).toHaveBeenCalledTimes(1);
  });
});
