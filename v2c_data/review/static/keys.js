// Navigation and the keyboard: every key of the help overlay; the fields' own keys.
import { ADJ_KEYS, onTracksKey, openTracks, submitTrack } from "./adjudicate.js";
import { setSave, showError } from "./api.js";
import { openClip, renderSelected } from "./clip.js";
import { complete } from "./completion.js";
import { impliedLater, nudge, review, saveCommand, saveComment, setBoundary, undoLast } from "./edits.js";
import { attachGapDrag, createClip, deleteClip, markAt, mergeNext, nextGap, openItem, splitHere, startCreate, viewKey } from "./gaps.js";
import { catchUpLive } from "./live.js";
import { jumpTo, setSpeed, step, toggleLoop, togglePlay } from "./player.js";
import { FACETS, buildSpec, loadQueue } from "./queue.js";
import { $, KEYS, S } from "./state.js";
import { refusedKey } from "./team.js";
import { attachDrag, drawTimelines } from "./timeline.js";

// ---------------------------------------------------------------- navigation
export function neighbour(d) {
  if (!S.view) return null;
  if (S.view.gap) {  // from a gap: the clip right after it (Tab) or right before it (Shift+Tab)
    const g = S.view.clip, nb = S.view.neighbours;
    const c = d > 0 ? nb.filter((x) => x.start_frame >= g.end_frame).sort((a, b) => a.start_frame - b.start_frame)[0]
      : nb.filter((x) => x.end_frame <= g.start_frame).sort((a, b) => b.end_frame - a.end_frame)[0];
    return c ? c.clip_id : null;
  }
  const list = S.view.neighbours.slice().sort((a, b) => a.start_frame - b.start_frame || (a.clip_id < b.clip_id ? -1 : 1));
  const i = list.findIndex((c) => c.clip_id === S.view.clip.clip_id);
  const n = list[i + d];
  return n ? n.clip_id : null;
}

export function queueStep(d) {
  const q = S.queue;
  if (!q.ids.length) return;
  const off = !S.view || q.ids.indexOf(viewKey()) < 0;  // off-queue: pos is where the clip was
  const p = Math.max(0, Math.min(q.ids.length - 1, off ? (d > 0 ? q.pos : q.pos - 1) : q.pos + d));
  if (p === q.pos && S.view && q.ids[p] === viewKey()) { setSave(d > 0 ? "end of the queue" : "start of the queue"); return; }
  q.pos = p;
  openItem(q.ids[p]).catch((e) => showError(e.message));
}

// ---------------------------------------------------------------- keys
export function onKey(e) {
  const t = e.target;
  const inField = t instanceof HTMLInputElement || t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement;
  if (!$("overlay").hidden) {
    if (e.key === "?" || e.key === "Escape") { $("overlay").hidden = true; e.preventDefault(); }
    return;
  }
  if (inField) {
    if (e.key === "Escape") { t.blur(); e.preventDefault(); }
    return;
  }
  if (onTracksKey(e)) return;  // the tracks of a video are open: their keys first
  if (e.ctrlKey || e.metaKey) return;
  const k = e.key;
  const done = () => e.preventDefault();
  if (refusedKey(k, e.altKey)) return done();
  if (e.altKey && (k === "ArrowLeft" || k === "ArrowRight")) { nudge(k === "ArrowLeft" ? -1 : 1); return done(); }
  switch (k) {
    case " ": togglePlay(); return done();
    case "ArrowLeft": step(e.shiftKey ? -10 : -1); return done();
    case "ArrowRight": step(e.shiftKey ? 10 : 1); return done();
    case "Home": jumpTo(S.view.clip.start_frame); return done();
    case "End": jumpTo(S.view.clip.end_frame - 1); return done();
    case "[": if (S.shown !== null) { if (S.view.gap) markAt("start"); else setBoundary("start", S.shown); } return done();
    case "]": if (S.shown !== null) { if (S.view.gap) markAt("end"); else setBoundary("end", S.shown); } return done();
    case "n": case "N": if (S.view.gap) startCreate(); return done();
    case "s": case "S": splitHere(); return done();
    case "m": case "M": mergeNext(); return done();
    case "Delete": deleteClip(); return done();
    case "g": case "G": nextGap(); return done();
    case "b": case "B": S.selected = S.selected === "start" ? "end" : "start"; renderSelected(); drawTimelines(); return done();
    case "l": case "L": toggleLoop(); return done();
    case "-": case "_": setSpeed(-1); return done();
    case "+": case "=": setSpeed(1); return done();
    case "Tab": { const n = neighbour(e.shiftKey ? -1 : 1); if (n) openClip(n); else setSave("no more clips in this video"); return done(); }
    case "j": case "J": queueStep(1); return done();
    case "k": case "K": queueStep(-1); return done();
    case "a": case "A": if (!S.view.gap) review("accepted"); return done();
    case "r": case "R": if (!S.view.gap) review("rejected"); return done();
    case "e": case "E": case "Enter": $("command").focus(); $("command").select(); return done();
    case "o": case "O": $("action-override").focus(); return done();
    case "w": case "W": $("why").focus(); return done();
    case "c": case "C": if (!S.view.gap) $("comment").focus(); return done();
    case "u": case "U": if (!S.view.gap) undoLast(); return done();
    case "f": case "F": $("queue-status").focus(); return done();
    case "t": case "T": openTracks(); return done();
    case "y": case "Y": submitTrack(); return done();
    case "?": $("overlay").hidden = false; return done();
    default: return undefined;
  }
}

export function wireFields() {
  $("command").addEventListener("input", () => { impliedLater(); complete(); });
  // Enter in the command or the override saves (or, on a gap, creates) and leaves the field,
  // so the next G / J / K is a key again, not a letter typed into it.
  const saveOrCreate = (e) => {
    if (e.key !== "Enter") return;
    e.preventDefault();
    e.target.blur();
    if (S.view && S.view.gap) createClip(); else saveCommand();
  };
  $("command").addEventListener("keydown", saveOrCreate);
  $("action-override").addEventListener("keydown", saveOrCreate);
  $("comment").addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); saveComment(); } });
  $("why").addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); e.target.blur(); } });
  $("edit").addEventListener("submit", (e) => e.preventDefault());
  $("btn-accept").addEventListener("click", () => review("accepted"));
  $("btn-reject").addEventListener("click", () => review("rejected"));
  $("btn-undo").addEventListener("click", undoLast);
  $("help-btn").addEventListener("click", () => { $("overlay").hidden = false; });
  $("stale-reload").addEventListener("click", () => openClip(S.view.clip.clip_id, { keepFrame: true }));
  $("stale-dismiss").addEventListener("click", () => { $("stale").hidden = true; setTimeout(catchUpLive, 0); });
  for (const id of ["queue-status", ...FACETS.map((f) => `f-${f}`), "f-since"]) {
    $(id).addEventListener("change", async () => {
      const first = await loadQueue(buildSpec(), null);
      await openItem(first);
      $(id).blur();
    });
  }
  const keys = $("keys");
  for (const [k, what] of [...KEYS, ...ADJ_KEYS]) {
    const tr = keys.insertRow(); tr.insertCell().textContent = k; tr.insertCell().textContent = what;
  }
  attachDrag($("tl-video"), "video");
  attachDrag($("tl-detail"), "detail");
  attachGapDrag($("tl-video"), "video");
  attachGapDrag($("tl-detail"), "detail");
  window.addEventListener("resize", drawTimelines);
}
