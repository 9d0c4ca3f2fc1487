// v2c-data review page: the entry point. Plain JavaScript as native ES modules, one per
// feature (state, api, queue, clip, player, edits, history, timeline, keys, live, team, gaps,
// completion), no build step, no third-party code. Every piece of user text reaches the page
// through textContent (or new Option(text)), never innerHTML, and the server's CSP forbids
// inline script: markup in a command, reason or comment shows as text and never runs.
import { api, showError } from "./api.js";
import { openClip } from "./clip.js";
import { openAt, openItem } from "./gaps.js";
import { neighbour, onKey, wireFields } from "./keys.js";
import { nearestIndex, seekIndex, watchFrames } from "./player.js";
import { loadQueue } from "./queue.js";
import { $, S } from "./state.js";
import { applyRole } from "./team.js";
import { coverage } from "./timeline.js";

// An address typed into the open page (#clip=ID, #video=V&frame=F, #q=SPEC) goes there; the
// page's own position updates use replaceState, which fires no hashchange.
export async function goToHash() {
  const h = new URLSearchParams(location.hash.slice(1));
  let first = null;
  if (h.has("q") && h.get("q") !== S.queue.spec) first = await loadQueue(h.get("q"), h.get("clip"));
  if (h.has("video")) await openAt(h.get("video"), Number(h.get("frame") || 0));
  else if (h.has("clip") && (!S.view || S.view.clip.clip_id !== h.get("clip"))) await openClip(h.get("clip"));
  else if (first !== null) await openItem(first);
}

export async function main() {
  wireFields();
  window.addEventListener("hashchange", () => { goToHash().catch((e) => showError(e.message)); });
  watchFrames();
  document.addEventListener("keydown", onKey);
  try {
    S.session = await api("GET", "/api/session");
    $("dataset").textContent = S.session.dataset;
    $("actor").textContent = `reviewing as ${S.session.actor}`;
    if (S.session.team) applyRole(S.session);
    const h = new URLSearchParams(location.hash.slice(1));
    const spec = h.has("q") ? h.get("q") : S.session.default_queue;
    const first = await loadQueue(spec, h.get("clip"));
    api("GET", "/api/vocabulary").then((v) => { S.vocab = v; }).catch(() => {});
    if (h.has("video")) await openAt(h.get("video"), Number(h.get("frame") || 0));
    else await openItem(first);
  } catch (e) {
    showError(e.message);
  }
  document.body.dataset.ready = "1";
}

// For the browser tests and the benchmarks, which drive the page as a person would but need
// to reach a frame or a clip exactly (module code has no globals).
window.v2c = { api, openClip, openAt, seekIndex, nearestIndex, neighbour, coverage };

main();
