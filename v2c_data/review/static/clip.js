// Opening a clip and rendering it: fields, review state, flags, neighbours.
import { api, showError } from "./api.js";
import { showModel } from "./completion.js";
import { flushNudge, impliedLater, review } from "./edits.js";
import { loadHistory } from "./history.js";
import { neighbour } from "./keys.js";
import { follow } from "./live.js";
import { nearestIndex, seekIndex } from "./player.js";
import { fillSelect, rememberPosition, renderQueuePos } from "./queue.js";
import { $, S, SPEEDS } from "./state.js";
import { applyClipRole } from "./team.js";
import { drawTimelines } from "./timeline.js";

// ---------------------------------------------------------------- opening a clip
export async function openClip(clipId, { keepFrame = false } = {}) {
  if (!clipId) { renderEmpty(); return; }
  const token = ++S.loadToken;
  S.openedAt = performance.now();
  flushNudge();
  const view = await api("GET", `/api/clip/${encodeURIComponent(clipId)}`);
  if (token !== S.loadToken) return;
  const keep = keepFrame && S.shown;
  S.view = view; S.bases[clipId] = view.version;
  $("stale").hidden = true; showError("");
  follow(view.clip.video_id);
  renderClip();
  renderQueuePos();
  rememberPosition();
  showModel(clipId, token);
  await loadPreview(view, token, keep ? S.shown : view.clip.start_frame);
  loadHistory();
  api("POST", "/api/prefetch", { clip_ids: prefetchIds() }).catch(() => {});
}

export function prefetchIds() {
  const q = S.queue, out = [];
  if (q.pos >= 0) for (const d of [1, -1, 2]) { const id = q.ids[q.pos + d]; if (id) out.push(id); }
  const nb = neighbour(1), pb = neighbour(-1);
  if (nb) out.push(nb); if (pb) out.push(pb);
  return out;
}

// Load a clip's preview and show ``frame`` (null: the frame on screen now, e.g. after a
// boundary edit asked for a preview of another range). Keys pressed while the new file
// loads move a target frame, applied once it can be shown.
export async function loadPreview(view, token, frame) {
  const v = $("video");
  $("loading").hidden = false;
  let p;
  try {
    p = view.preview || await api("GET", `/api/preview/${encodeURIComponent(view.clip.clip_id)}`);
  } catch (e) {
    $("loading").hidden = true;
    showError(`preview: ${e.message}`);
    return;
  }
  if (token !== S.loadToken) return;
  if (v.getAttribute("src") !== p.url) {
    S.swapTarget = frame ?? S.shown ?? view.clip.start_frame;
    S.swapping = true;
    $("frame-no").textContent = "…";
    $("frame-no").dataset.frame = "";
    v.src = p.url;
    v.playbackRate = SPEEDS[S.speed];
    await new Promise((res) => {
      const done = () => { v.removeEventListener("loadeddata", done); v.removeEventListener("error", done); res(); };
      v.addEventListener("loadeddata", done); v.addEventListener("error", done);
    });
    S.swapping = false;
    if (token !== S.loadToken) return;
    frame = S.swapTarget;
  }
  S.preview = p;
  S.shown = null;
  $("loading").hidden = true;
  seekIndex(nearestIndex(frame ?? view.clip.start_frame));
  drawTimelines();
}

export function renderEmpty() {
  S.view = null;
  for (const id of ["s-clip", "s-video", "s-command", "s-action"]) $(id).textContent = "—";
  $("s-status").textContent = "queue empty";
  $("queue-pos").textContent = "queue empty";
}

// ---------------------------------------------------------------- rendering
export function renderClip() {
  const c = S.view.clip, r = S.view.review;
  $("s-clip").textContent = c.clip_id;
  $("s-video").textContent = c.video_id;
  $("s-command").textContent = c.command;
  $("s-action").textContent = c.action ?? "(not tagged)";
  // on a video several people annotate: whose track this clip is (the page shows only its own)
  $("s-track").textContent = c.track ?? ""; $("s-track").hidden = $("s-track-k").hidden = !c.track;
  const st = $("s-status");
  st.textContent = r.status;
  st.className = `v badge st-${r.status}`;
  $("t-range-kind").textContent = S.view.gap ? "gap" : "clip";
  $("t-range").textContent = `${c.start_frame}–${c.end_frame - 1} (end ${c.end_frame} excl., ${c.end_frame - c.start_frame} frames)`;
  renderSelected();
  const cmd = $("command");
  if (document.activeElement !== cmd) {
    cmd.value = c.command;
    $("vocab-warn").textContent = "";  // the warning was about the words typed, not this clip's
  }
  const opts = [["", "(implied by the command)"], ...S.session.actions.map((a) => [a, a])];
  fillSelect($("action-override"), opts, "");
  $("implied").textContent = "…";
  $("implied-note").textContent = "";
  impliedLater(0);
  $("comment").value = r.comment ?? "";
  const info = $("review-info");
  info.replaceChildren();
  const lines = [
    `status: ${r.status}${r.reviewer ? ` by ${r.reviewer}` : ""}`,
    `comment: ${r.comment || "—"}`,
    `split: ${c.split ?? "—"} · verb: ${c.verb ?? "—"}`,
    `dataset version ${S.view.version}`,
  ];
  for (const t of S.view.flags || []) lines.push(`validate: ${t}`);
  for (const t of lines) { const d = document.createElement("div"); d.textContent = t; info.append(d); }
  applyClipRole();
  renderGapButtons();
}

// On a gap there is no clip to accept, reject or undo: those buttons are disabled, and the
// style sheet hides them while body[data-gap] is "1" (roles hide them with the hidden attribute).
export function renderGapButtons() {
  const gap = Boolean(S.view && S.view.gap);
  document.body.dataset.gap = gap ? "1" : "0";
  for (const id of ["btn-accept", "btn-reject"]) $(id).disabled = gap;
  if (gap) { $("btn-undo").disabled = true; $("btn-undo").title = "no clip here: nothing to undo"; }
}

export function renderSelected() {
  const c = S.view.clip;
  if (S.view.gap) {  // no clip to select the edges of: the marks of the clip to create
    const m = S.mark || { start: null, end: null };
    $("t-selected").textContent = m.start === null && m.end === null ? "nothing yet: [ and ] mark a new clip"
      : `new clip (first frame ${m.start ?? "?"}, last ${m.end === null ? "?" : m.end - 1})`;
    return;
  }
  const f = S.selected === "start" ? c.start_frame : c.end_frame - 1;
  $("t-selected").textContent = `${S.selected} (${S.selected === "start" ? "first" : "last"} frame ${f})`;
}

export function renderFrame() {
  const p = S.preview;
  if (!p || S.shown === null) return;
  const c = S.view.clip;
  $("frame-no").textContent = String(S.shown);
  $("frame-no").dataset.frame = String(S.shown);
  const where = S.shown < c.start_frame ? "before clip" : S.shown >= c.end_frame ? "after clip" : "";
  $("frame-where").textContent = where;
  $("s-frame").textContent = where ? `${S.shown} (${where})` : String(S.shown);
  drawTimelines();
}
