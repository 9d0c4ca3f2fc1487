// Edits, all through the server's annotate API: the write chain (one at a time, each with the version read), the implied action.
import { api, setSave, showError } from "./api.js";
import { loadPreview, renderClip, renderSelected } from "./clip.js";
import { openAt } from "./gaps.js";
import { loadHistory } from "./history.js";
import { LIVE, catchUpLive } from "./live.js";
import { jumpTo } from "./player.js";
import { refreshCounts } from "./queue.js";
import { $, NUDGE_SAVE_MS, S } from "./state.js";
import { drawTimelines } from "./timeline.js";

// ---------------------------------------------------------------- edits (all through the server's annotate API)
export function reasonFor(what) {
  const why = $("why").value.trim();
  return why ? `${what}: ${why}` : `review page: ${what}`;
}

// Writes go out one at a time, in order: each carries the version the page last read of
// that clip, and the next one is sent only after the previous one's answer moved it on.
export let writeChain = Promise.resolve();
export let pendingWrites = 0;
// Queue one write (``run``: async, sends it and handles its answer): counted as pending
// (body[data-pending]) from now until it is answered, sent after the writes before it.
export function chainWrite(run) {
  pendingWrites += 1;
  document.body.dataset.pending = String(pendingWrites);
  setSave("saving…");
  const p = writeChain.then(async () => {
    try {
      return await run();
    } finally {
      pendingWrites -= 1;
      document.body.dataset.pending = String(pendingWrites);
      if (LIVE.deferred) setTimeout(catchUpLive, 0);  // a live change held back while this page wrote
    }
  });
  writeChain = p.catch(() => null);
  return p;
}

export function enqueueWrite(clipId, label, send) {
  return chainWrite(async () => {
    const body = send.body();
    body.base_version = S.bases[clipId];
    try {
      const r = await api("POST", `/api/clip/${encodeURIComponent(clipId)}/${send.path}`, body);
      if (r.batch_id) LIVE.own.add(r.batch_id);  // the team server's live update of it is this page's own
      if (r.deleted) { setSave(label(r)); openAt(r.video_id, r.start_frame); return r; }
      S.bases[clipId] = r.view.version;
      if (S.view && S.view.clip.clip_id === clipId) afterWrite(r, label(r));
      else setSave(label(r));
      return r;
    } catch (e) {
      if (S.view && S.view.clip.clip_id === clipId) writeFailed(e, body);
      else showError(`not saved (${clipId}): ${e.message}`);
      return null;
    }
  });
}

export function saveEdit(fields, what) {
  if (!S.view) return null;
  const reason = reasonFor(what);
  $("why").value = "";
  return enqueueWrite(S.view.clip.clip_id, (r) => `saved (${what}) → version ${r.version}`,
                      { path: "edit", body: () => ({ reason, ...fields }) });
}

export function afterWrite(r, message) {
  const rangeChanged = r.clip.start_frame !== S.view.clip.start_frame || r.clip.end_frame !== S.view.clip.end_frame;
  S.view = r.view;
  renderClip();
  setSave(message);
  showError("");
  $("stale").hidden = true;
  loadHistory();
  refreshCounts();
  // A new preview only when the clip now reaches past the one loaded (its context shrank to nothing).
  const fr = S.preview ? S.preview.frames : null;
  if (rangeChanged && fr && (S.view.clip.start_frame < fr[0] || S.view.clip.end_frame - 1 > fr.at(-1))) {
    loadPreview(S.view, S.loadToken, null);
  } else drawTimelines();
}

export function writeFailed(e, body) {
  setSave("not saved");
  if (e.status === 409 && e.data && e.data.stale) showStale(e.data, body);
  else showError(`not saved: ${e.message}`);
}

export const BODY_KEY = { start_frame: "start", end_frame: "end" };

export function showStale(d, body) {
  $("stale").hidden = false;
  $("stale-text").textContent = d.error;
  const tb = $("stale").querySelector("tbody");
  tb.replaceChildren();
  for (const row of d.conflicts || []) {
    const tr = document.createElement("tr");
    const key = BODY_KEY[row.field] || row.field;
    const saw = "base" in row ? row.base : (row.field in S.view.clip ? S.view.clip[row.field] : S.view.review[row.field]);
    const mine = row.yours ?? body[key];
    const now = row.changed_by ? `${fmt(row.current)} (by ${row.changed_by})` : fmt(row.current);
    for (const t of [row.field, fmt(saw), now, fmt(mine)]) {
      const td = document.createElement("td"); td.textContent = t; tr.append(td);
    }
    tb.append(tr);
  }
}

export function fmt(v) { return v === null || v === undefined ? "—" : String(v); }

export function setBoundary(which, frame) {
  const c = S.view.clip;
  let start = c.start_frame, end = c.end_frame;
  if (which === "start") start = frame; else end = frame + 1;
  S.selected = which;
  if (start >= end) { showError(`start ${start} must come before the end ${end}; not saved`); return null; }
  renderSelected();
  return saveEdit({ start, end }, which === "start" ? `start at frame ${start}` : `end after frame ${end - 1}`);
}

export function nudge(d) {
  if (!S.view) return;
  const c = S.view.clip;
  const n = S.nudge || { start: c.start_frame, end: c.end_frame, timer: null };
  if (S.selected === "start") n.start += d; else n.end += d;
  if (n.start < 0 || n.start >= n.end) { showError("a clip needs start < end and start ≥ 0"); return; }
  S.nudge = n;
  const f = S.selected === "start" ? n.start : n.end - 1;
  $("t-selected").textContent = `${S.selected} (${S.selected === "start" ? "first" : "last"} frame ${f}) …`;
  drawTimelines();
  if (S.preview) jumpTo(f);
  clearTimeout(n.timer);
  n.timer = setTimeout(flushNudge, NUDGE_SAVE_MS);
}

export function flushNudge() {
  const n = S.nudge;
  if (!n) return;
  clearTimeout(n.timer);
  S.nudge = null;
  const c = S.view.clip;
  if (n.start !== c.start_frame || n.end !== c.end_frame) saveEdit({ start: n.start, end: n.end }, `nudge ${S.selected}`);
}

export async function saveCommand() {
  const text = $("command").value;
  const override = $("action-override").value;
  const fields = {};
  if (text.trim() !== S.view.clip.command) fields.command = text;
  if (override) fields.action = override;
  if (!Object.keys(fields).length) { setSave("nothing to save"); return; }
  await saveEdit(fields, fields.command !== undefined ? "command edited" : "action override");
}

export function review(status) {
  if (!S.view || S.view.gap) return null;
  const comment = $("comment").value;
  return enqueueWrite(S.view.clip.clip_id, (r) => `${status} → version ${r.version}`,
                      { path: "review", body: () => ({ status, comment }) });
}

export function saveComment() {
  if (!S.view || S.view.gap) return null;  // a gap has no clip to comment on
  const comment = $("comment").value;
  return enqueueWrite(S.view.clip.clip_id, (r) => `comment saved → version ${r.version}`,
                      { path: "comment", body: () => ({ comment }) });
}

export function undoLast() {
  if (!S.view || S.view.gap) return null;
  if ($("btn-undo").disabled) { setSave(`not undone: ${$("btn-undo").title}`); return null; }
  const reason = reasonFor("undo");
  return enqueueWrite(S.view.clip.clip_id, (r) => `undid batch ${r.undone} → version ${r.version}`,
                      { path: "undo", body: () => ({ reason }) });
}

// The implied-action line says which text its answer is for (data-command). While the field
// holds other text it shows "…", never the answer for the text before; an empty field needs
// no server ("empty command" at once).
export function commandKey(text) { return text.trim().split(/\s+/).filter(Boolean).join(" ").toLowerCase(); }

export function impliedPending(text) {
  const el = $("implied"), key = commandKey(text);
  if (!key) {
    el.textContent = "—"; el.dataset.action = ""; el.dataset.command = "";
    $("implied-note").textContent = "empty command";
    return true;
  }
  if (el.dataset.command !== key || el.textContent === "…") {
    el.textContent = "…"; el.dataset.action = ""; delete el.dataset.command;
    $("implied-note").textContent = "";
  }
  return false;
}

export let impliedTimer = null;
export function impliedLater(delay = 120) {
  clearTimeout(impliedTimer);
  if (impliedPending($("command").value)) return;
  impliedTimer = setTimeout(async () => {
    const text = $("command").value;
    try {
      const r = await api("POST", "/api/implied-action", { command: text });
      if ($("command").value !== text) return;
      $("implied").dataset.command = commandKey(text);
      $("implied").textContent = r.action ?? "—";
      $("implied").dataset.action = r.action ?? "";
      const notes = [];
      if (r.error) notes.push(r.error);
      if (r.flags.length) notes.push(`uncertain: ${r.flags.join(", ")}`);
      const c = S.view && S.view.clip;
      if (c && text.trim() === c.command && c.action && r.action && c.action !== r.action) {
        notes.push(`the clip's action ${c.action} overrides it`);
      }
      $("implied-note").textContent = notes.join(" · ");
    } catch (e) { $("implied-note").textContent = e.message; }
  }, delay);
}
