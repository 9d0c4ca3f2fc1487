// Adjudication: the tracks of a video several people annotated, stacked, where they differ
// marked, and the result built with one key per choice, committed as one audited batch.
import { api, setSave, showError } from "./api.js";
import { openClip } from "./clip.js";
import { $, S } from "./state.js";

export const ADJ = { data: null, result: [], cursor: 0, names: [] };

// the keys of the panel (the help overlay lists them too)
export const ADJ_KEYS = [
  ["Y", "submit my track of this video (given to several annotators)"],
  ["T", "the tracks of this video, stacked (several annotators; reviewers)"],
  ["1 … 9 (tracks open)", "take track N's segment at the cursor into the result"],
  ["Shift+1 … 9", "take track N whole"],
  ["Alt+1 … 9", "the result's segment at the cursor takes track N's command there"],
  ["← / → (tracks open)", "cursor to the previous / next boundary of any track"],
  [", / .", "cursor one frame back / forward"],
  ["[ / ] (tracks open)", "the result's segment at the cursor starts / the one before it ends at the cursor (take a boundary: ← / → to a track's, then [ or ])"],
  ["Backspace", "drop the result's segment at the cursor"],
  ["Enter (tracks open)", "commit the result as the video's clips (one batch)"],
  ["Esc", "close the tracks"],
];

const isOpen = () => !$("adjudicate").hidden;

// An annotator's track of a video given to several people is done: the reviewer sees it then.
export async function submitTrack() {
  if (!S.view) return;
  const vid = S.view.clip.video_id;
  try {
    const r = await api("POST", `/api/video/${encodeURIComponent(vid)}/submit`, {});
    const waiting = Object.entries(r.holders).filter(([, at]) => at === null).map(([n]) => n);
    setSave(r.all_submitted ? `submitted ${vid}: every track is in, a reviewer adjudicates next`
      : `submitted ${vid}; waiting for ${waiting.join(", ")}`);
  } catch (e) { showError(e.message); }
}

export async function openTracks() {
  if (!S.view) return;
  const vid = S.view.clip.video_id;
  try {
    ADJ.data = await api("GET", `/api/video/${encodeURIComponent(vid)}/tracks`);
  } catch (e) { showError(e.message); return; }
  ADJ.names = Object.keys(ADJ.data.tracks).sort();
  if (!ADJ.names.length) { setSave(`video ${vid} has no tracks (it was annotated once)`); return; }
  ADJ.result = ADJ.data.own.map((c) => ({ start_frame: c.start_frame, end_frame: c.end_frame, command: c.command, track: null }));
  ADJ.cursor = S.shown ?? S.view.clip.start_frame;
  $("adjudicate").hidden = false;
  render();
}

function at(list, f) { return list.find((c) => c.start_frame <= f && f < c.end_frame); }

function take(seg, name) {
  const s = { start_frame: seg.start_frame, end_frame: seg.end_frame, command: seg.command, track: name };
  // the result keeps its other segments, cut back where the taken one lies over them
  const out = [];
  for (const r of ADJ.result) {
    if (r.end_frame <= s.start_frame || s.end_frame <= r.start_frame) { out.push(r); continue; }
    if (r.start_frame < s.start_frame) out.push({ ...r, end_frame: s.start_frame });
    if (s.end_frame < r.end_frame) out.push({ ...r, start_frame: s.end_frame });
  }
  out.push(s);
  ADJ.result = out.sort((a, b) => a.start_frame - b.start_frame);
}

// "[": the result segment at (or next after) the cursor starts at the cursor; "]": the one
// before the cursor ends there. A neighbour that touched the moved boundary follows it, one
// that would overlap gives way: segments never overlap.
function moveBoundary(which) {
  const f = ADJ.cursor, R = ADJ.result;
  const i = which === "start" ? R.findIndex((r) => r.end_frame > f) : R.findLastIndex((r) => r.start_frame < f);
  if (i < 0) { setSave(`no segment of the result ${which === "start" ? "at or after" : "before"} frame ${f}`); return; }
  const r = R[i];
  if (which === "start") {
    const old = r.start_frame, p = R[i - 1];
    r.start_frame = f;
    if (p && (p.end_frame === old || p.end_frame > f)) p.end_frame = f;
  } else {
    const old = r.end_frame, n = R[i + 1];
    r.end_frame = f;
    if (n && (n.start_frame === old || n.start_frame < f)) n.start_frame = f;
  }
  ADJ.result = R.filter((x) => x.end_frame > x.start_frame);
}

function boundaries() {
  const b = new Set([0, ADJ.data.frames]);
  for (const n of ADJ.names) for (const c of ADJ.data.tracks[n]) { b.add(c.start_frame); b.add(c.end_frame); }
  return [...b].sort((x, y) => x - y);
}

export function onTracksKey(e) {
  if (!isOpen() || e.ctrlKey || e.metaKey) return false;  // the browser's own shortcuts stay
  const done = () => { e.preventDefault(); render(); return true; };
  const digit = /^Digit([1-9])$/.exec(e.code);
  if (digit) {
    const name = ADJ.names[Number(digit[1]) - 1];
    if (!name) { setSave(`no track ${digit[1]}`); return done(); }
    const segs = ADJ.data.tracks[name];
    if (e.shiftKey) { ADJ.result = []; for (const s of segs) take(s, name); return done(); }
    const s = at(segs, ADJ.cursor);
    if (e.altKey) {
      const r = at(ADJ.result, ADJ.cursor);
      if (r && s) { r.command = s.command; r.track = name; } else setSave("nothing at the cursor to take a command from / into");
      return done();
    }
    if (s) take(s, name); else setSave(`${name} has no segment at frame ${ADJ.cursor}`);
    return done();
  }
  switch (e.key) {
    case "Escape": $("adjudicate").hidden = true; e.preventDefault(); return true;
    // the cursor reaches the video's end too (frames): a boundary, where "]" ends the last segment
    case "ArrowRight": { const b = boundaries().find((f) => f > ADJ.cursor); if (b !== undefined) ADJ.cursor = b; return done(); }
    case "ArrowLeft": { const b = boundaries().reverse().find((f) => f < ADJ.cursor); if (b !== undefined) ADJ.cursor = b; return done(); }
    case ",": ADJ.cursor = Math.max(0, ADJ.cursor - 1); return done();
    case ".": ADJ.cursor = Math.min(ADJ.data.frames, ADJ.cursor + 1); return done();
    case "[": case "]": moveBoundary(e.key === "[" ? "start" : "end"); return done();
    case "Backspace": ADJ.result = ADJ.result.filter((r) => r !== at(ADJ.result, ADJ.cursor)); return done();
    case "Enter": commit(); e.preventDefault(); return true;
    default: e.preventDefault(); return true;  // the page's other keys wait while the tracks are open
  }
}

async function commit() {
  const vid = ADJ.data.video_id;
  if (!ADJ.result.length) { setSave("the result is empty: take segments with 1 … 9 first"); return; }
  try {
    const r = await api("POST", `/api/video/${encodeURIComponent(vid)}/adjudicate`, { segments: ADJ.result, base_version: ADJ.data.version });
    ADJ.data = r;
    $("adjudicate").hidden = true;
    if (r.own.length) await openClip(r.own[0].clip_id);
    setSave(`adjudicated ${vid}: ${r.own.length} clip(s), version ${r.version}`);  // last: the page is there
  } catch (e) {
    showError(e.status === 409 ? `the tracks changed since they were opened (${e.message}); press T again` : e.message);
  }
}

function row(label, segs, frames, cls) {
  const tr = document.createElement("div"); tr.className = "adj-row";
  const name = document.createElement("span"); name.className = "adj-name"; name.textContent = label;
  const lane = document.createElement("div"); lane.className = "adj-lane";
  for (const c of segs) {
    const d = document.createElement("div"); d.className = `adj-seg ${cls}`;
    d.style.left = `${(100 * c.start_frame) / frames}%`;
    d.style.width = `${(100 * (c.end_frame - c.start_frame)) / frames}%`;
    d.textContent = c.command; d.title = `${c.start_frame}–${c.end_frame} ${c.command}${c.track ? ` (from ${c.track})` : ""}`;
    lane.appendChild(d);
  }
  tr.append(name, lane);
  return tr;
}

function render() {
  const d = ADJ.data, n = d.frames || 1;
  $("adj-title").textContent = `tracks of ${d.video_id} (${n} frames)`;
  const box = $("adj-rows"); box.replaceChildren();
  ADJ.names.forEach((name, i) => {
    const sub = d.holders && name in d.holders ? (d.holders[name] ? " ✓" : " …") : "";
    box.appendChild(row(`${i + 1} ${name}${sub}`, d.tracks[name], n, "adj-track"));
  });
  box.appendChild(row("result", ADJ.result, n, "adj-result"));
  for (const lane of box.querySelectorAll(".adj-lane")) {
    for (const [a, b] of d.differ) {
      const m = document.createElement("div"); m.className = "adj-differ";
      m.style.left = `${(100 * a) / n}%`; m.style.width = `${(100 * (b - a)) / n}%`;
      lane.appendChild(m);
    }
    const cur = document.createElement("div"); cur.className = "adj-cursor";
    cur.style.left = `${Math.min(100, (100 * (ADJ.cursor + 0.5)) / n)}%`;
    lane.appendChild(cur);
  }
  const pairs = d.pairs.map((p) => `${p.a} / ${p.b}: F1@50 ${fmt(p["f1@50"])}, Edit ${fmt(p.edit)}, frames ${fmt(p.frame_accuracy)}`);
  $("adj-agree").textContent = pairs.join(" · ");
  $("adj-cursor").textContent = `cursor frame ${ADJ.cursor}; result ${ADJ.result.length} segment(s)`;
}

const fmt = (v) => (v === null || v === undefined ? "n/a" : v.toFixed(1));
