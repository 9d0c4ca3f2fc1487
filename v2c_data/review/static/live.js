// Live updates (team server): the batches that touch the video on screen, pushed by the server.
import { api, showError } from "./api.js";
import { openClip } from "./clip.js";
import { pendingWrites } from "./edits.js";
import { openAt } from "./gaps.js";
import { refreshCounts } from "./queue.js";
import { $, S } from "./state.js";

// Live updates (team server): the server pushes every batch that touches the video on
// screen; a change by someone else reloads the clip view unless this page is mid-edit.
export const LIVE = { source: null, video: null, own: new Set(), deferred: null, leaving: false };

export function follow(videoId) {
  if (!S.session || !S.session.team || LIVE.video === videoId) return;
  if (LIVE.source) LIVE.source.close();
  LIVE.video = videoId;
  // since: the version the view on screen was read at, so a batch committed between that read
  // and this subscription is not missed; after a drop (a server restart) EventSource sends
  // Last-Event-ID by itself and the server replays from there.
  const since = S.view && Number.isInteger(S.view.version) ? `&since=${S.view.version}` : "";
  const es = new EventSource(`/api/events?video=${encodeURIComponent(videoId)}${since}`);
  LIVE.source = es;
  es.addEventListener("change", (ev) => onLiveChange(JSON.parse(ev.data)));
  es.addEventListener("bye", () => { es.close(); toLogin(); });
}

export function onLiveChange(m) {
  if (LIVE.own.has(m.batch_id) || (m.actor === S.session.user && pendingWrites > 0)) return;  // this page's own
  document.body.dataset.liveVersion = String(m.version);
  const what = m.clips.length === 1 ? m.clips[0] : `${m.clips.length} clips`;
  $("live").textContent = `${m.actor} changed ${what} (${m.fields.join(", ") || m.command})`;
  $("live").hidden = false;
  if (!S.view) return;
  const cur = S.view.clip.clip_id;
  const editing = [$("command"), $("comment"), $("why"), $("action-override")].includes(document.activeElement);
  if (S.view.gap) {  // a gap: look again at the frame on screen (a clip made there now covers it)
    if (editing || S.mark.start !== null || S.mark.end !== null) return;  // mid-creation: the create says if it is stale
    const at = S.shown != null ? S.shown : S.view.clip.start_frame;
    openAt(S.view.clip.video_id, at).then(refreshCounts).catch((e) => showError(e.message));
    return;
  }
  if (pendingWrites > 0 || editing || S.nudge) {
    if (m.clips.includes(cur)) { LIVE.deferred = cur; $("live").textContent += ": shown once you leave the field"; }
    return;
  }
  openClip(cur, { keepFrame: true }).then(refreshCounts).catch((e) => showError(e.message));
}

// A change that came in while this page was mid-edit is shown once the person leaves the
// field and this page's own writes are answered (a stale edit's panel waits for its reload).
export function catchUpLive() {
  const cur = S.view && S.view.clip.clip_id;
  if (!LIVE.deferred || LIVE.deferred !== cur) { LIVE.deferred = null; return; }
  const editing = [$("command"), $("comment"), $("why")].includes(document.activeElement);
  if (pendingWrites > 0 || editing || S.nudge || !$("stale").hidden) return;
  LIVE.deferred = null;
  $("live").textContent = $("live").textContent.replace(": shown once you leave the field", "");
  openClip(cur, { keepFrame: true }).then(refreshCounts).catch((e) => showError(e.message));
}

// One way out to the login form (logout, the stream's bye, a 401): a second navigation
// would abort the first one.
export function toLogin() {
  if (LIVE.leaving) return;
  LIVE.leaving = true;
  if (LIVE.source) LIVE.source.close();
  location.assign("/login");
}
