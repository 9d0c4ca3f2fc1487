// The review queue and its filters: the menus, the position, the page's address.
import { api } from "./api.js";
import { viewKey } from "./gaps.js";
import { $, S } from "./state.js";

// ---------------------------------------------------------------- queue and filters
export const FACETS = ["action", "verb", "person", "camera", "activity"];
// Fields that follow from another change; the history lists them by name only.
export const DERIVED = new Set(["verb", "action_id", "pos_tags", "clip_reason", "clip_status", "reviewer"]);

export function fillSelect(sel, options, value) {
  sel.replaceChildren();
  for (const [val, text] of options) sel.add(new Option(text, val));
  sel.value = value;
  if (sel.value !== value) sel.value = options.length ? options[0][0] : "";
}

export function parseSpec(spec) {
  const out = {};
  for (const part of (spec || "").split(",")) {
    const i = part.indexOf(":");
    if (i > 0) out[part.slice(0, i)] = part.slice(i + 1);
    else if (part) out.status = part;
  }
  return out;
}

export function buildSpec() {
  const parts = [];
  const st = $("queue-status").value;
  if (st) parts.push(st);
  for (const f of FACETS) { const v = $(`f-${f}`).value; if (v) parts.push(`${f}:${v}`); }
  const since = $("f-since").value;
  if (since) parts.push(`since:${since}`);
  return parts.join(",");
}

export function renderFilters(q) {
  const spec = parseSpec(q.spec);
  const sc = Object.fromEntries(q.facets.status || []);
  const qopts = q.queues.map(([val, label]) => [val, `${label} (${q.queue_counts[val] ?? 0})`]);
  fillSelect($("queue-status"), qopts, q.menu || spec.status || "all");
  for (const f of FACETS) {
    const counts = q.facets[f] || [];
    fillSelect($(`f-${f}`), [["", "any"], ...counts.map(([v, n]) => [v, `${v} (${n})`])], spec[f] || "");
  }
  fillSelect($("f-since"), [["", "—"], ...q.tags.map((t) => [t, t])], spec.since || "");
  const c = Object.entries(sc).map(([k, n]) => `${k} ${n}`).join(" · ");
  $("counts").textContent = `${q.ids.length} in queue · ${c}`;
}

export async function loadQueue(spec, wantClip) {
  const q = await api("GET", `/api/queue?spec=${encodeURIComponent(spec)}`);
  S.queue = { spec: q.spec, ids: q.ids, pos: -1, gaps: q.gaps || null };
  renderFilters(q);
  let pos = wantClip ? q.ids.indexOf(wantClip) : -1;
  if (pos < 0) {
    const saved = Number(localStorage.getItem(`v2c-pos:${q.spec}`) || 0);
    pos = Math.min(Math.max(saved, 0), q.ids.length - 1);
  }
  S.queue.pos = pos;
  if (wantClip && q.ids.indexOf(wantClip) < 0) return wantClip;  // open it anyway, off-queue
  return q.ids[pos] || null;
}

export async function refreshCounts() {
  try {
    const q = await api("GET", `/api/queue?spec=${encodeURIComponent(S.queue.spec)}`);
    if (q.spec === S.queue.spec) { S.queue.gaps = q.gaps || null; mergeQueue(q.ids); }
    renderFilters(q);
    renderQueuePos();
  } catch (_) { /* counts are a convenience; the next queue load shows them */ }
}

// The queue after a write: a clip that left it (accepted, say) is shown off-queue, and J / K
// go on from where it was, so header, menu and position count the same clips.
export function mergeQueue(fresh) {
  const q = S.queue, cur = viewKey();
  const at = cur ? q.ids.indexOf(cur) : -1;
  if (cur && at >= 0 && fresh.indexOf(cur) < 0) {
    const index = new Map(fresh.map((id, k) => [id, k]));
    const next = q.ids.slice(at + 1).find((id) => index.has(id));
    q.pos = next === undefined ? fresh.length : index.get(next);
  }
  q.ids = fresh;
}

export function renderQueuePos() {
  const q = S.queue;
  const inq = S.view ? q.ids.indexOf(viewKey()) : -1;
  if (inq >= 0) q.pos = inq;
  const el = $("queue-pos");
  el.dataset.inQueue = inq >= 0 ? "1" : "0";
  if (inq >= 0) el.textContent = `${inq + 1} / ${q.ids.length}`;
  else if (S.view) el.textContent = `not in this queue (${S.view.review.status}) · ${q.ids.length} in queue`;
  else el.textContent = q.ids.length ? `${q.ids.length} in queue` : "queue empty";
}

export function rememberPosition() {
  if (!S.view) return;
  const h = S.view.gap ? new URLSearchParams({ video: S.view.clip.video_id, frame: String(S.shown ?? S.view.clip.start_frame), q: S.queue.spec })
    : new URLSearchParams({ q: S.queue.spec, clip: S.view.clip.clip_id });
  history.replaceState(null, "", `#${h.toString()}`);
  localStorage.setItem(`v2c-pos:${S.queue.spec}`, String(Math.max(S.queue.pos, 0)));
}
