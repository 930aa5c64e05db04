// The one POST of a task form by fetch, for the ranking and the choice widgets (frontend/src/ranking.js, choice.js).

/** The outcomes that keep the rater on the task page: the answer was refused and nothing was stored. */
export const REFUSED = new Set(["invalid", "playback", "wait"]);

/** POST `form` with `fetchFn`, marked busy meanwhile. The server's JSON answer ({outcome, problems, next, ...}),
 * or null when there is none (a network error, or a page instead of JSON): then the caller posts the plain form. */
export async function postAnswer(form, fetchFn) {
  form.setAttribute("aria-busy", "true");
  const body = new FormData(form); // fires "formdata": the events are current
  try {
    const resp = await fetchFn(form.action || form.ownerDocument.location.href, {
      method: "POST", body, credentials: "same-origin",
      headers: { Accept: "application/json", "X-Ranking-Widget": "1" },
    });
    return (resp.headers.get("Content-Type") || "").includes("application/json") ? await resp.json() : null;
  } catch {
    return null;
  } finally {
    form.removeAttribute("aria-busy");
  }
}
