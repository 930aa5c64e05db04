// The page's one object for tests and benchmarks, `window.motionEvalHooks` (docs/player.md): what the
// players show and what the page recorded, read from outside without reaching into modules. The product
// never reads it; it is set when players are mounted.
//   players[i]: one per clip element, in page order - element, controller, state ({ready, error, fallback,
//               frame, nFrames, fps, playing, speed, loop, renders, ticks}), frame, playing, speed,
//               jointOnPage(j) (page pixel of joint j as drawn), displayedJoint(j) ([x, y, z] as drawn)
//   recorder:   the page's PlaybackRecorder (events.js): played(), the log, toJSON()
export const hooks = { players: [], recorder: null };

export function publishHooks(recorder) {
  hooks.recorder = recorder;
  window.motionEvalHooks = hooks;
}
