// Entry point for rater and researcher pages: mounts every `.motion-player`, `.motion-grid`,
// `[data-ranking-form]` and `[data-choice-form]` on the page (markup contract in docs/player.md).
import css from "./player.css?inline";
import { mountPlayers, installPageShortcuts } from "./controller.js";
import { RankingWidget } from "./ranking.js";
import { ChoiceWidget } from "./choice.js";
import { pageRecorder } from "./events.js";
import { injectStyle } from "./dom.js";

export function mountAll(root = document) {
  injectStyle(css);
  const controllers = mountPlayers(root);
  const forms = [...root.querySelectorAll("form[data-ranking-form]:not([data-ranking-ready])")].flatMap((form) => {
    form.dataset.rankingReady = "";
    const blocks = [...form.querySelectorAll("[data-ranking-block]")]; // one ranking per question
    if (!blocks.length) return [new RankingWidget(form)];
    return blocks.map((block, i) => new RankingWidget(form, undefined, { root: block, primary: i === 0 }));
  });
  for (const form of root.querySelectorAll("form[data-choice-form]:not([data-choice-ready])")) {
    form.dataset.choiceReady = "";
    forms.push(new ChoiceWidget(form));
  }
  return { controllers, forms };
}

window.MotionEval = { mountAll, recorder: pageRecorder };
if (document.readyState === "loading") {
  document.addEventListener("DOMContentLoaded", () => mountAll());
} else {
  mountAll();
}
installPageShortcuts();
