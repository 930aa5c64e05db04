// DOM helpers every entry point shares: the player's stylesheet put in once, and one element builder.

const STYLE_ID = "motioneval-player-css";

/** Add the player's (bundled) stylesheet to the page once, however many entry points mount players. */
export function injectStyle(css, doc = document) {
  if (doc.getElementById(STYLE_ID)) return;
  const style = doc.createElement("style");
  style.id = STYLE_ID;
  style.textContent = css;
  doc.head.append(style);
}

/** An element: `text` sets its textContent (so server and visitor text stays inert), `on` maps events to
 * listeners, `true` makes an empty attribute, null / undefined / false leave the attribute out; falsy
 * children are skipped, so optional parts can be written inline. */
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "text") e.textContent = v;
    else if (k === "on") for (const [ev, fn] of Object.entries(v)) e.addEventListener(ev, fn);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c) e.append(c);
  return e;
}
