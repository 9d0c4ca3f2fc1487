// The page's state (one object, S), its constants and the key list.
export const $ = (id) => document.getElementById(id);
export const SPEEDS = [0.25, 0.5, 0.75, 1, 1.25, 1.5, 2, 3, 4];
export const NUDGE_SAVE_MS = 500;   // a run of Alt+arrow nudges is saved as one batch
export const KEYS = [
  ["Space", "play / pause"],
  ["← / →", "previous / next frame"],
  ["Shift+← / Shift+→", "10 frames back / forward"],
  ["Home / End", "jump to the clip's first / last frame"],
  ["[", "set the clip start at the current frame"],
  ["]", "set the clip end at the current frame (it becomes the last frame)"],
  ["B", "select the other boundary (start / end)"],
  ["Alt+← / Alt+→", "nudge the selected boundary by one frame"],
  ["L", "loop the clip with its context"],
  ["- / +", "slower / faster (0.25× – 4×)"],
  ["Tab / Shift+Tab", "next / previous clip of the same video"],
  ["J / K", "next / previous item in the queue"],
  ["A / R", "accept / reject the clip"],
  ["E or Enter", "edit the command (Enter saves, Esc leaves)"],
  ["O", "override the action"],
  ["W", "write why (the reason logged with the next edit)"],
  ["C", "comment (Enter saves)"],
  ["U", "undo the last batch of this clip"],
  ["F", "the queue and filter menus (Tab moves between them, Esc goes back)"],
  ["[ / ] on a gap", "mark the start / end of a new clip at the current frame"],
  ["N", "on a gap: type the new clip's command (Enter creates the clip)"],
  ["drag on a timeline", "on a gap: mark a new clip from the frame pressed to the frame released ([ ] N)"],
  ["S", "split the clip at the current frame"],
  ["M", "merge the clip with the next clip of the video"],
  ["Delete", "delete the clip (asks once)"],
  ["G", "the next gap of the video (frames no clip covers)"],
  ["?", "this list"],
];

export const S = {
  session: null,
  queue: { spec: "", ids: [], pos: -1 },
  view: null,          // the server's clip view
  bases: {},           // clip id -> the dataset version the page last read that clip at
  preview: null,       // sidecar: frames[], pts[], url
  pi: 0,               // preview index the page wants / shows
  shown: null,         // source frame really on screen (from the video's own timestamps)
  selected: "start",
  loop: false,
  speed: 3,
  nudge: null,         // {start, end, timer}
  openedAt: null,      // performance.now() when a clip was asked for (first-frame timing)
  swapping: false,     // a new preview file is loading
  swapTarget: null,    // the source frame to show once it has
  timings: [],
  loadToken: 0,
  undo: null,          // what U would undo (the history's undo: batch, command, undoable, why)
  mark: { start: null, end: null },  // a new clip marked on a gap ([ and ])
  vocab: null,         // the dataset's words for completion
};
window.__v2c = S;  // for the browser tests and the benchmark (read only)
