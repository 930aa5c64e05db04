// @vitest-environment happy-dom
// The choice widget (pairwise, best of N): keys choose within a question, every question answered before Submit
// (with the server's sentences), events recorded, a refusal shown in place, the plain radios stay the answer.
import { describe, expect, it, vi } from "vitest";
import { ChoiceWidget, keyToIndex, listWords, missingText } from "../src/choice.js";
import { PlaybackRecorder } from "../src/events.js";

const PAIR = [["same", "About the same"], ["all_bad", "Both bad"]];

function buildForm({ n = 2, questions = [["overall", "Which description matches the motion better?"]], verdicts = PAIR,
  attrs = "", options = {} } = {}) {
  const labels = "ABCD".slice(0, n).split("");
  document.body.innerHTML = `
    <div class="motion-grid">${labels.map((l) => `<div class="motion-player" data-label="${l}"></div>`).join("")}</div>
    <form data-choice-form data-n="${n}" ${attrs} action="/r/s/task/1/">
      ${questions.map(([key, q], i) => `<fieldset class="choice-question" data-question="${key}">
        <legend><span class="q-number">${questions.length > 1 ? `${i + 1}. ` : ""}</span>${q}</legend>
        <div class="choice-picks">${labels.map((l, k) => `<label class="choice-option choice-pick" data-label="${l}">
          <input type="radio" name="choice-${key}" value="${k}"><span class="choice-key">${l}</span><span class="choice-text">text ${l}</span></label>`).join("")}</div>
        <div class="choice-verdicts">${verdicts.map(([v, w]) => `<label class="choice-option choice-verdict">
          <input type="radio" name="choice-${key}" value="${v}"><span class="choice-text">${w}</span></label>`).join("")}</div>
      </fieldset>`).join("")}
      <div class="errorlist ranking-errors" id="ranking-errors" aria-live="polite" data-server-errors="0"></div>
      <input type="hidden" name="events" value="">
      <p><button type="submit">Submit</button></p>
    </form>`;
  const form = document.querySelector("form");
  const recorder = new PlaybackRecorder(() => 0);
  const widget = new ChoiceWidget(form, recorder, options);
  return { form, widget, recorder };
}

const key = (el, k) => el.dispatchEvent(new KeyboardEvent("keydown", { key: k, bubbles: true, cancelable: true }));
const submit = (form) => form.dispatchEvent(new Event("submit", { bubbles: true, cancelable: true }));

describe("the pure parts", () => {
  it("maps keys to shown candidates", () => {
    expect(keyToIndex("a", 2)).toBe(0);
    expect(keyToIndex("B", 2)).toBe(1);
    expect(keyToIndex("2", 2)).toBe(1);
    expect(keyToIndex("c", 2)).toBe(null);
    expect(keyToIndex("4", 4)).toBe(3);
    expect(keyToIndex("5", 4)).toBe(null);
    expect(keyToIndex("Enter", 4)).toBe(null);
  });
  it("words a missing answer as the server does (backend/raters/answers.py)", () => {
    expect(listWords(["A", "B"])).toBe("A or B");
    expect(missingText("Q", ["A", "B"], ["About the same", "Both bad"], false))
      .toBe("Please choose A or B, “About the same” or “Both bad”.");
    expect(missingText("Which looks natural?", ["A", "B", "C", "D"], ["All good", "All bad"], true))
      .toBe("“Which looks natural?”: Please choose A, B, C or D, “All good” or “All bad”.");
  });
});

describe("ChoiceWidget", () => {
  it("chooses with A/B and 1–4 inside a question, and records it", () => {
    const { form, recorder } = buildForm({ n: 4, verdicts: [["all_good", "All good"], ["all_bad", "All bad"]] });
    const first = form.querySelector("input[value='0']");
    first.focus();
    key(first, "c");
    expect(form.querySelector("input[value='2']").checked).toBe(true);
    key(first, "4");
    expect(form.querySelector("input[value='3']").checked).toBe(true);
    expect(recorder.touched).toBe(true);
    expect(recorder.log.at(-1)[3]).toBe("overall=3");
    expect(JSON.parse(form.querySelector("input[name=events]").value).input).toBe("choice");
  });

  it("refuses to send until every question is answered, naming each missing one", () => {
    const fetch = vi.fn();
    const { form } = buildForm({ questions: [["text", "Matches the text?"], ["natural", "Looks natural?"]],
      attrs: "data-submit-fetch", options: { fetch } });
    form.querySelector("input[name='choice-text'][value='1']").click();
    submit(form);
    expect(fetch).not.toHaveBeenCalled();
    expect(form.querySelector("#ranking-errors").textContent)
      .toContain("“Looks natural?”: Please choose A or B, “About the same” or “Both bad”.");
    expect(form.querySelector("[data-question=natural]").classList.contains("missing")).toBe(true);
    expect(document.activeElement).toBe(form.querySelector("input[name='choice-natural']"));
  });

  it("sends with fetch and shows a refusal in place", async () => {
    const fetch = vi.fn(async () => ({
      headers: new Headers({ "Content-Type": "application/json" }),
      json: async () => ({ outcome: "playback", problems: ["Motion A was not played to the end."] }),
    }));
    const navigate = vi.fn();
    const { form, widget } = buildForm({ attrs: "data-submit-fetch", options: { fetch, navigate } });
    form.querySelector("input[value='same']").click();
    submit(form);
    await vi.waitFor(() => expect(widget.sending).toBe(false));
    await Promise.resolve();
    const body = fetch.mock.calls[0][1].body;
    expect(body.get("choice-overall")).toBe("same");
    expect(navigate).not.toHaveBeenCalled();
    expect(form.querySelector("#ranking-errors").textContent).toContain("Motion A was not played to the end.");
  });

  it("opens the next page after an accepted answer", async () => {
    const fetch = vi.fn(async () => ({
      headers: new Headers({ "Content-Type": "application/json" }),
      json: async () => ({ outcome: "accepted", next: "/r/s/task/2/" }),
    }));
    const navigate = vi.fn();
    const { form } = buildForm({ attrs: "data-submit-fetch", options: { fetch, navigate } });
    form.querySelector("input[value='0']").click();
    submit(form);
    await vi.waitFor(() => expect(navigate).toHaveBeenCalledWith("/r/s/task/2/"));
  });

  it("points at the player of the candidate under the pointer or focus", () => {
    const { form } = buildForm();
    form.querySelector(".choice-pick[data-label=B]").dispatchEvent(new Event("focusin", { bubbles: true }));
    expect(document.querySelector(".motion-player[data-label=B]").classList.contains("mp-highlight")).toBe(true);
  });
});
