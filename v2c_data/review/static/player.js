// The frame-exact player: the preview's frames by their timestamps, stepping, speed, loop.
import { showError } from "./api.js";
import { renderFrame } from "./clip.js";
import { $, S, SPEEDS } from "./state.js";

// ---------------------------------------------------------------- frame-exact player
export function nearestIndex(frame) {
  const fr = S.preview.frames;
  let best = 0;
  for (let i = 0; i < fr.length; i++) if (Math.abs(fr[i] - frame) < Math.abs(fr[best] - frame)) best = i;
  return best;
}

// The preview index presented at media time t: the last frame whose own timestamp is <= t.
export function indexAt(t) {
  const pts = S.preview.pts;
  let lo = 0, hi = pts.length - 1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (pts[mid] <= t + 0.0005) lo = mid; else hi = mid - 1;
  }
  return lo;
}

// Seek to the middle of a frame's display interval, never to its edge: no rounding can land
// on the neighbour.
export function timeOf(i) {
  const pts = S.preview.pts;
  const next = i + 1 < pts.length ? pts[i + 1] : pts[i] + 1 / (S.preview.fps || 15);
  return (pts[i] + next) / 2;
}

export function seekIndex(i) {
  const n = S.preview.frames.length;
  S.pi = Math.max(0, Math.min(n - 1, i));
  $("video").currentTime = timeOf(S.pi);
}

export function presented(mediaTime) {
  if (!S.preview) return;
  const i = indexAt(mediaTime);
  const v = $("video");
  if (!v.paused) S.pi = i;
  S.shown = S.preview.frames[i];
  if (S.openedAt !== null) {
    S.timings.push({ clip: S.view.clip.clip_id, first_frame_ms: performance.now() - S.openedAt });
    S.openedAt = null;
  }
  renderFrame();
  if (S.loop && !v.paused && i >= S.preview.frames.length - 1) v.currentTime = timeOf(0);
}

export function watchFrames() {
  const v = $("video");
  const cb = (_now, meta) => { presented(meta.mediaTime); v.requestVideoFrameCallback(cb); };
  v.requestVideoFrameCallback(cb);
  // A paused seek may present no new frame (the same frame again); read the time then.
  v.addEventListener("seeked", () => { if (v.paused && S.preview) presented(v.currentTime); });
  v.addEventListener("ended", () => { if (S.loop) { v.currentTime = timeOf(0); v.play(); } else renderPlay(); });
  v.addEventListener("play", renderPlay);
  v.addEventListener("pause", renderPlay);
}

export function renderPlay() {
  const v = $("video");
  $("t-play").textContent = v.paused ? "paused" : "playing";
}

export function step(d) {
  const v = $("video");
  if (S.swapping) { S.swapTarget += d; return; }
  if (!S.preview) return;
  if (!v.paused) v.pause();
  seekIndex(S.pi + d);
}

export function togglePlay() {
  const v = $("video");
  if (v.paused) {
    if (S.pi >= S.preview.frames.length - 1) seekIndex(0);
    v.play().catch((e) => showError(`play: ${e.message}`));
  } else {
    v.pause();
    seekIndex(indexAt(v.currentTime));
  }
}

export function setSpeed(d) {
  S.speed = Math.max(0, Math.min(SPEEDS.length - 1, S.speed + d));
  $("video").playbackRate = SPEEDS[S.speed];
  $("t-speed").textContent = `${SPEEDS[S.speed]}×`;
}

export function toggleLoop() {
  S.loop = !S.loop;
  $("t-loop").className = S.loop ? "on" : "off";
}

export function jumpTo(frame) {
  if (S.swapping) { S.swapTarget = frame; return; }
  step(0);
  seekIndex(nearestIndex(frame));
}
