// @vitest-environment happy-dom
import { beforeEach, describe, expect, it } from "vitest";
import { readFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { parseRanking, formatRanking, exampleRanking, RankingWidget } from "../src/ranking.js";
import { PlaybackRecorder } from "../src/events.js";

// happy-dom replaces URL, so the fixture is found by path.
const FIXTURE = join(dirname(fileURLToPath(import.meta.url)), "fixtures", "ranking_cases.json");
const { cases: CASES } = JSON.parse(readFileSync(FIXTURE, "utf8"));

describe("parseRanking: the table shared with the server's parser", () => {
  it.each(CASES.map((c) => [JSON.stringify(c.text.slice(0, 30)), c]))("%s", (_, c) => {
    const r = parseRanking(c.text, c.n);
    if (c.order) expect(r).toEqual({ order: c.order, errors: [] });
    else expect(r).toEqual({ order: null, errors: c.errors });
  });

  it("round-trips with formatRanking", () => {
    expect(formatRanking(parseRanking("3,1,0,2", 4).order)).toBe("3,1,0,2");
  });

  it("gives the AMT example for n candidates", () => {
    expect(exampleRanking(6)).toBe("2,1,3,4,5,0");
    expect(exampleRanking(2)).toBe("1,0");
  });
});

function buildForm(n = 4) {
  document.body.innerHTML = `
    <form data-ranking-form data-n="${n}">
      <ol>${[...Array(n).keys()].map((k) => `<li data-index="${k}">candidate ${k}</li>`).join("")}</ol>
      <input type="text" name="ranking" value="">
      <input type="hidden" name="events" value="">
    </form>`;
  const form = document.querySelector("form");
  const recorder = new PlaybackRecorder(() => 0);
  const widget = new RankingWidget(form, recorder);
  return { form, widget, recorder, field: form.querySelector('[name="ranking"]'), events: () => JSON.parse(form.querySelector('[name="events"]').value) };
}

const order = () => [...document.querySelectorAll("li[data-index]")].map((li) => Number(li.dataset.index));
const li = (k) => document.querySelector(`li[data-index="${k}"]`);
const key = (el, k, extra = {}) => el.dispatchEvent(new KeyboardEvent("keydown", { key: k, bubbles: true, cancelable: true, ...extra }));

describe("RankingWidget", () => {
  beforeEach(() => {
    document.body.innerHTML = "";
  });

  it("starts untouched with an empty field", () => {
    const { field, events } = buildForm();
    expect(field.value).toBe("");
    expect(events()).toMatchObject({ touched: false, input: "none", played: {}, log: [] });
  });

  it("typing a valid ranking reorders the list; an invalid one says why and keeps the list", () => {
    const { field, events } = buildForm();
    field.value = "3,1,0,2";
    field.dispatchEvent(new Event("input"));
    expect(order()).toEqual([3, 1, 0, 2]);
    expect(li(3).dataset.rank).toBe("1st");
    field.value = "3,3,0";
    field.dispatchEvent(new Event("input"));
    expect(order()).toEqual([3, 1, 0, 2]);
    expect(document.querySelector("#ranking-errors").textContent).toBe("3 is listed twice. 1 and 2 are missing.");
    expect(events()).toMatchObject({ touched: true, input: "typed" });
    expect(events().log.at(-1)).toEqual([0, "rank", null, "3,3,0"]);
  });

  it("keyboard: Space picks up, arrows move, the field follows", () => {
    const { field, events } = buildForm();
    key(li(2), " ");
    key(li(2), "ArrowUp");
    key(li(2), "ArrowUp");
    key(li(2), " ");
    expect(order()).toEqual([2, 0, 1, 3]);
    expect(field.value).toBe("2,0,1,3");
    key(li(0), "ArrowDown"); // not picked up: only moves the focus
    expect(field.value).toBe("2,0,1,3");
    key(li(3), "ArrowUp", { altKey: true }); // Alt+arrow moves directly
    expect(field.value).toBe("2,0,3,1");
    expect(events()).toMatchObject({ touched: true, input: "keyboard" });
  });

  it("drag: dropping an item below another fills the field in list order", () => {
    const { field, events } = buildForm();
    // lay the items out 40 px apart, as a browser would
    document.querySelectorAll("li").forEach((el) => {
      el.getBoundingClientRect = () => {
        const i = [...el.parentElement.children].indexOf(el);
        return { top: i * 40, height: 40, bottom: i * 40 + 40, left: 0, right: 200, width: 200 };
      };
    });
    const pointer = (el, type, y) => el.dispatchEvent(new PointerEvent(type, { bubbles: true, button: 0, clientY: y, pointerId: 1 }));
    pointer(li(0), "pointerdown", 10);
    pointer(li(0), "pointermove", 100); // above the middle of item 3: goes before it
    expect(order()).toEqual([1, 2, 0, 3]);
    pointer(li(0), "pointermove", 150); // below every middle: goes last
    pointer(li(0), "pointerup", 150);
    expect(order()).toEqual([1, 2, 3, 0]);
    expect(field.value).toBe("1,2,3,0");
    expect(li(0).dataset.rank).toBe("4th");
    expect(events()).toMatchObject({ touched: true, input: "drag" });
  });

  it("a drag that ends where it started changes nothing", () => {
    const { field, events } = buildForm();
    li(1).dispatchEvent(new PointerEvent("pointerdown", { bubbles: true, button: 0, clientY: 50 }));
    li(1).dispatchEvent(new PointerEvent("pointerup", { bubbles: true, button: 0, clientY: 50 }));
    expect(field.value).toBe("");
    expect(events().touched).toBe(false);
  });

  it("submitting writes the latest events into the hidden field", () => {
    const { form, recorder, events } = buildForm();
    recorder.register("main", 10);
    recorder.markPlayed("main", 0, 9, 10, 0);
    form.dispatchEvent(new Event("submit", { cancelable: true }));
    expect(events().played).toEqual({ main: { fraction: 1, completed: true } });
  });
});

describe("PlaybackRecorder", () => {
  it("counts frames played over, holds short clips on their last frame, and caps the log", () => {
    const r = new PlaybackRecorder(() => 0);
    r.register("0", 10);
    r.register("1", 4);
    r.markPlayed("0", 0, 0, 10, 0);
    r.markPlayed("1", 0, 0, 10, 0);
    r.markPlayed("0", 0, 2.5, 10);
    r.markPlayed("1", 0, 2.5, 10);
    expect(r.played()).toEqual({ 0: { fraction: 0.3, completed: false }, 1: { fraction: 0.75, completed: false } });
    r.markPlayed("0", 2.5, 12, 10); // wrapped around the loop
    r.markPlayed("1", 2.5, 12, 10);
    expect(r.played()).toEqual({ 0: { fraction: 1, completed: true }, 1: { fraction: 1, completed: true } });
    for (let i = 0; i < 600; i++) r.record("scrub", "0", i);
    expect(r.toJSON().log.length).toBe(500);
    expect(r.toJSON().log_dropped).toBe(100);
  });
});
