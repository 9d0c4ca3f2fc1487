// New clips: gaps, create, split, merge, delete.
import { api, setSave, showError } from "./api.js";
import { loadPreview, openClip, renderClip, renderSelected } from "./clip.js";
import { chainWrite, flushNudge, impliedLater, review, writeFailed } from "./edits.js";
import { loadHistory } from "./history.js";
import { LIVE, follow } from "./live.js";
import { jumpTo, nearestIndex, seekIndex } from "./player.js";
import { refreshCounts, rememberPosition, renderQueuePos } from "./queue.js";
import { $, S } from "./state.js";
import { can } from "./team.js";
import { TL, drawTimelines } from "./timeline.js";

// ---------------------------------------------------------------- new clips: gaps, create, split, merge, delete
// A gap (frames no clip covers, or a video without clips) is shown like a clip whose
// clip_id is null: the same player, stepping, speeds and loop; [ and ] mark a new clip.
export async function openAt(videoId, frame) {
  const token = ++S.loadToken;
  flushNudge();
  const loc = await api("GET", `/api/video/${encodeURIComponent(videoId)}/locate?frame=${Math.max(0, frame | 0)}`);
  if (token !== S.loadToken) return;
  if (loc.clip_id) { await openClip(loc.clip_id); if (S.preview) seekIndex(nearestIndex(frame)); return; }
  const g = loc.gap;
  const p = await api("GET", `/api/video/${encodeURIComponent(videoId)}/gap-preview?start=${g.start}&end=${g.end}&frame=${frame}`);
  if (token !== S.loadToken) return;
  S.view = { gap: true, version: loc.version, preview: p, neighbours: loc.neighbours, flags: [], video: { frames: loc.frames },
             refused: loc.refused,  // the team server: creating here may be refused (an annotator's unassigned video)
             clip: { clip_id: null, video_id: videoId, start_frame: g.start, end_frame: g.end, command: "", action: null },
             review: { status: "gap", reviewer: null, comment: null } };
  S.mark = { start: null, end: null };
  $("stale").hidden = true; showError("");
  follow(videoId);  // live updates on a gap too: another person's clip made here replaces the gap
  renderClip();
  $("s-clip").textContent = `gap ${g.start}–${g.end - 1} (${g.frames} frames, no clip)`;
  loadHistory();
  renderQueuePos();
  await loadPreview(S.view, token, frame);
  rememberPosition();
}

// The unannotated queue holds gaps, not clips: its ids are "gap:VIDEO:START" and S.queue.gaps
// has their frames. The item on screen is named the same way, so J / K and the position count it.
export function viewKey() {
  if (!S.view) return null;
  return S.view.gap ? `gap:${S.view.clip.video_id}:${S.view.clip.start_frame}` : S.view.clip.clip_id;
}

export function openItem(id) {
  const g = id && S.queue.gaps ? S.queue.gaps[id] : null;
  return g ? openAt(g.video_id, g.start) : openClip(id);
}

export function nextGap() {
  const v = S.view;
  if (!v) return;
  const spans = v.neighbours.map((c) => [c.start_frame, c.end_frame]).sort((a, b) => a[0] - b[0]);
  let cur = v.clip.end_frame;
  for (const [a, b] of spans) { if (a > cur) break; if (b > cur) cur = b; }  // past the clips that follow on
  if (cur >= (v.video.frames ?? 0)) { setSave("no gap after this one in the video"); return; }
  openAt(v.clip.video_id, cur);
}

export function markAt(which) {
  const f = S.shown;
  if (which === "start") S.mark.start = f; else S.mark.end = f + 1;
  if (S.mark.start !== null && S.mark.end !== null && S.mark.end <= S.mark.start) S.mark[which === "start" ? "end" : "start"] = null;
  const m = S.mark;
  document.body.dataset.mark = `${m.start ?? ""}-${m.end ?? ""}`;
  setSave(`new clip: ${m.start ?? "?"}–${m.end === null ? "?" : m.end - 1}`);
  renderSelected();
  drawTimelines();
}

export function drawMarks(g, X, top, h) {
  if (!S.view || !S.view.gap) return;
  const m = S.mark;
  g.fillStyle = "rgba(176,71,143,.45)";
  if (m.start !== null && m.end !== null) g.fillRect(X(m.start), top, Math.max(1, X(m.end) - X(m.start)), h - top);
  g.fillStyle = "#ff4fc8";
  for (const f of [m.start, m.end]) if (f !== null) g.fillRect(X(f) - 1, top, 2, h - top);
}

export function startCreate(note = "") {
  const m = S.mark, g = S.view.clip;
  if (m.start === null && m.end === null) { setSave("mark the new clip first: [ at its first frame, ] at its last"); return; }
  if (m.start === null) m.start = g.start_frame;
  if (m.end === null) m.end = g.end_frame;
  document.body.dataset.mark = `${m.start}-${m.end}`;
  renderSelected();  // the transport line shows the edge the gap gave, as the status line does
  drawTimelines();
  $("command").value = "";
  $("command").focus();
  impliedLater(0);
  setSave(`new clip ${m.start}–${m.end - 1}${note}: type its command, Enter creates it`);
}

// On a gap, a drag across either timeline marks a new clip: the frame under the pointer going
// down and the one going up are its first and last ([ and ]), then N (the command field opens;
// Enter creates it through the same path as the keys). A drag reaching over a clip is clamped
// to the open gap, and says so; a drag that starts on a clip or another gap opens that instead.
export function frameAtX(t, x) { return Math.max(0, Math.min(t.to - 1, Math.floor(t.from + (x / t.w) * (t.to - t.from)))); }

export function gapDragRange(a, b) {
  const g = S.view.clip;
  let start = Math.min(a, b), end = Math.max(a, b) + 1, note = "";
  if (start < g.start_frame || end > g.end_frame) {
    const hit = S.view.neighbours.filter((n) => n.start_frame < end && start < n.end_frame).map((n) => n.clip_id);
    start = Math.max(start, g.start_frame); end = Math.min(end, g.end_frame);
    note = ` (clamped to the gap ${g.start_frame}–${g.end_frame - 1}: the drag reached over ${hit.join(", ") || "the gap's end"})`;
  }
  return { start, end, note };
}

export function attachGapDrag(canvas, key) {
  canvas.addEventListener("pointerdown", (ev) => {
    const t = TL[key];
    if (!t || !S.view || !S.view.gap || ev.button !== 0) return;
    const f = frameAtX(t, ev.offsetX), g = S.view.clip;
    if (f < g.start_frame || f >= g.end_frame) {
      const hit = S.view.neighbours.find((n) => n.start_frame <= f && f < n.end_frame);
      if (hit) openClip(hit.clip_id); else openAt(g.video_id, f);
      return;
    }
    canvas.setPointerCapture(ev.pointerId);
    TL.make = { key, from: f, to: f };
  });
  canvas.addEventListener("pointermove", (ev) => {
    const d = TL.make, t = TL[key];
    if (!d || d.key !== key) return;
    d.to = frameAtX(t, ev.offsetX);
    const r = gapDragRange(d.from, d.to);
    S.mark = { start: r.start, end: r.end };
    renderSelected();
    drawTimelines();
  });
  canvas.addEventListener("pointerup", (ev) => {
    const d = TL.make, t = TL[key];
    if (!d || d.key !== key) return;
    TL.make = null;
    d.to = frameAtX(t, ev.offsetX);
    if (d.to === d.from) {  // a click: go to that frame
      if (S.preview && d.from >= S.preview.frames[0] && d.from <= S.preview.frames.at(-1)) jumpTo(d.from);
      return;
    }
    const r = gapDragRange(d.from, d.to);
    S.mark = { start: r.start, end: r.end };
    startCreate(r.note);
  });
}

// Structural writes are queued with the others (one at a time, each with the version read).
export function structural(url, body, label, after) {
  return chainWrite(async () => {
    try {
      const r = await api("POST", url, body);
      if (r.batch_id) LIVE.own.add(r.batch_id);
      setSave(label(r));
      await after(r);
      refreshCounts();  // the queue (a gap filled, a clip gone) and the menu's counts
      return r;
    } catch (e) {
      writeFailed(e, body);
      return null;
    }
  });
}

export function createClip() {
  const m = S.mark, v = S.view;
  if (!v || !v.gap || m.start === null || m.end === null) { setSave("mark the new clip first ([ and ], then N)"); return null; }
  const body = { start: m.start, end: m.end, command: $("command").value, base_version: v.version };
  const override = $("action-override").value;
  if (override) body.action = override;  // a verb that implies no class: the class chosen, as an edit takes it
  $("command").blur();
  return structural(`/api/video/${encodeURIComponent(v.clip.video_id)}/create`, body,
                    (r) => `created ${r.clip.clip_id} → version ${r.version}`,
                    async (r) => { S.mark = { start: null, end: null }; await openClip(r.clip.clip_id); });
}

export function clipWrite(path, body, label) {
  if (!S.view || S.view.gap) return null;
  const id = S.view.clip.clip_id;
  return structural(`/api/clip/${encodeURIComponent(id)}/${path}`, { ...body, base_version: S.bases[id] }, label,
                    async (r) => {
                      if (r.deleted) { await openAt(r.video_id, r.start_frame); return; }
                      S.bases[id] = r.view.version; await openClip(id, { keepFrame: true });
                    });
}

export function splitHere() {
  if (S.shown === null) return null;
  return clipWrite("split", { at: S.shown }, (r) => `split at frame ${S.shown} → version ${r.version}`);
}

export function mergeNext() { return clipWrite("merge-next", {}, (r) => `merged with ${r.merged} → version ${r.version}`); }

export function deleteClip() {
  if (!S.view || S.view.gap) return null;
  if (!window.confirm(`Delete clip ${S.view.clip.clip_id}? (U on the gap's neighbours cannot bring it back; revert can)`)) return null;
  return clipWrite("delete", {}, (r) => `deleted ${r.deleted} → version ${r.version}`);
}
