// The timelines (the whole video, the clip with its context) and dragging boundaries on them.
import { openClip } from "./clip.js";
import { saveEdit } from "./edits.js";
import { drawMarks, openAt } from "./gaps.js";
import { jumpTo } from "./player.js";
import { $, S } from "./state.js";

// ---------------------------------------------------------------- timelines
export function lanes(clips) {
  const ends = [], out = new Map();
  for (const c of clips.slice().sort((a, b) => a.start_frame - b.start_frame)) {
    let l = ends.findIndex((e) => e <= c.start_frame);
    if (l < 0) { l = ends.length; ends.push(0); }
    ends[l] = c.end_frame; out.set(c.clip_id, l);
  }
  return [out, Math.max(1, ends.length)];
}

export const TL = { video: null, detail: null, drag: null };

export function drawTimeline(canvas, from, to) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const X = (f) => ((f - from) / Math.max(1, to - from)) * w;
  const cur = S.view.clip;
  const clips = S.view.neighbours.map((c) => (c.clip_id === cur.clip_id ? pending(c) : c));
  const [laneOf, nl] = lanes(clips);
  const top = 14, lh = (h - top - 4) / nl;
  // gaps: frames no clip covers; overlaps: frames two clips cover
  const cover = coverage(clips, from, to);
  for (const [a, b, n] of cover) {
    if (n === 0) { g.fillStyle = "rgba(255,107,107,.35)"; g.fillRect(X(a), top, Math.max(1, X(b) - X(a)), h - top); }
    if (n > 1) { g.fillStyle = "rgba(255,180,84,.45)"; g.fillRect(X(a), top, Math.max(1, X(b) - X(a)), h - top); }
  }
  for (const c of clips) {
    const y = top + laneOf.get(c.clip_id) * lh;
    const isCur = c.clip_id === cur.clip_id;
    g.fillStyle = isCur ? "#5fb3ff" : statusColour(c.status);
    g.fillRect(X(c.start_frame) + 1, y + 2, Math.max(1, X(c.end_frame) - X(c.start_frame) - 2), lh - 4);
    if (isCur) {
      g.fillStyle = "#ffffff";
      for (const [which, f] of [["start", c.start_frame], ["end", c.end_frame]]) {
        g.fillRect(X(f) - (S.selected === which ? 2 : 1), top, S.selected === which ? 4 : 2, h - top);
      }
    }
  }
  if (S.preview && canvas.id === "tl-video") {
    g.strokeStyle = "rgba(255,255,255,.5)";
    g.strokeRect(X(S.preview.frames[0]), 1, X(S.preview.frames.at(-1) + 1) - X(S.preview.frames[0]), h - 2);
  }
  drawMarks(g, X, top, h);
  if (S.shown !== null) {
    g.fillStyle = "#ffb454";
    g.fillRect(X(S.shown + 0.5) - 1, 0, 2, h);
  }
  g.fillStyle = "#9aa1b2"; g.font = "11px sans-serif";
  g.fillText(String(from), 2, 11);
  const end = String(to); g.fillText(end, w - g.measureText(end).width - 2, 11);
  return { from, to, X, w };
}

export function pending(c) {
  if (!S.nudge) return c;
  return { ...c, start_frame: S.nudge.start, end_frame: S.nudge.end };
}

export function coverage(clips, from, to) {
  const ev = new Map();
  const add = (f, d) => ev.set(f, (ev.get(f) || 0) + d);
  for (const c of clips) {
    if (c.end_frame <= from || c.start_frame >= to) continue;  // outside the window: covers none of it
    add(Math.max(from, c.start_frame), 1); add(Math.min(to, c.end_frame), -1);
  }
  add(from, 0); add(to, 0);
  const keys = [...ev.keys()].filter((k) => k >= from && k <= to).sort((a, b) => a - b);
  const out = [];
  let n = 0;
  for (let i = 0; i < keys.length - 1; i++) { n += ev.get(keys[i]); out.push([keys[i], keys[i + 1], n]); }
  return out;
}

export function statusColour(st) {
  return { accepted: "#2f7d57", rejected: "#a34545", fixed: "#7b5ea8", proposed: "#b0478f" }[st] || "#4a5163";
}

export function drawTimelines() {
  if (!S.view) return;
  TL.video = drawTimeline($("tl-video"), 0, Math.max(S.view.video.frames || 0, ...S.view.neighbours.map((c) => c.end_frame)));
  if (S.preview) TL.detail = drawTimeline($("tl-detail"), S.preview.frames[0], S.preview.frames.at(-1) + 1);
}

export function attachDrag(canvas, key) {
  canvas.addEventListener("pointerdown", (ev) => {
    const t = TL[key];
    if (!t || !S.view || S.view.gap) return;  // on a gap a drag marks a new clip (attachGapDrag)
    const x = ev.offsetX, c = pending(S.view.clip);
    const near = (f) => Math.abs(t.X(f) - x) <= 6;
    const which = near(c.start_frame) ? "start" : near(c.end_frame) ? "end" : null;
    if (!which) {  // a click elsewhere jumps there (inside the preview) or opens the clip under it
      const f = Math.floor(t.from + (x / t.w) * (t.to - t.from));
      if (S.preview && f >= S.preview.frames[0] && f <= S.preview.frames.at(-1)) jumpTo(f);
      else { const hit = S.view.neighbours.find((n) => n.start_frame <= f && f < n.end_frame); if (hit) openClip(hit.clip_id); else openAt(S.view.clip.video_id, f); }
      return;
    }
    S.selected = which;
    canvas.setPointerCapture(ev.pointerId);
    TL.drag = { which, start: c.start_frame, end: c.end_frame, key };
  });
  canvas.addEventListener("pointermove", (ev) => {
    const d = TL.drag, t = TL[key];
    if (!d || d.key !== key) return;
    const f = Math.round(t.from + (ev.offsetX / t.w) * (t.to - t.from));
    if (d.which === "start") d.start = Math.max(0, Math.min(f, d.end - 1)); else d.end = Math.max(f, d.start + 1);
    S.nudge = { start: d.start, end: d.end, timer: null };
    drawTimelines();
  });
  canvas.addEventListener("pointerup", () => {
    const d = TL.drag;
    if (!d || d.key !== key) return;
    TL.drag = null;
    S.nudge = null;
    const c = S.view.clip;
    if (d.start !== c.start_frame || d.end !== c.end_frame) saveEdit({ start: d.start, end: d.end }, `drag ${d.which}`);
    else drawTimelines();
  });
}
