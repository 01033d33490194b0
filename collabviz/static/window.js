// collabviz window: the Rerun web viewer (its own wasm, served by the rerun
// binary and proxied by collabviz on loopback), the results list and the viser
// panel, side by side. The viewer is driven through its Viewer Control API
// (WebHandle.viewer_control, protobuf-encoded requests; viewer_state to read back).
"use strict";

// --- this run's secret (collabviz/access.py) -------------------------------------------
// It comes in the printed address (?token=...), is kept for this tab only (sessionStorage:
// per origin and tab; a reload finds it, no other server on 127.0.0.1 ever sees it, as a
// cookie would), leaves the address bar, and goes with every request this page makes.
const SECRET = (() => {
  const given = new URLSearchParams(location.search).get("token");
  if (given) sessionStorage.setItem("collabviz-token", given);
  if (location.search) history.replaceState(null, "", location.pathname);
  return given || sessionStorage.getItem("collabviz-token") || "";
})();
const withSecret = (path) => path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(SECRET);
const request = (path, init = {}) => fetch(path, { ...init, headers: { ...(init.headers || {}), "X-Collabviz-Token": SECRET } });

// --- a minimal protobuf wire encoder/decoder (only what the Viewer Control API needs) ---
const pb = {
  varint(n) {
    let v = BigInt(n), out = [];
    do { let b = Number(v & 0x7fn); v >>= 7n; out.push(v ? b | 0x80 : b); } while (v);
    return out;
  },
  field(no, wire, payload) { return [...pb.varint((no << 3) | wire), ...payload]; },
  bytes(no, arr) { return pb.field(no, 2, [...pb.varint(arr.length), ...arr]); },
  str(no, s) { return pb.bytes(no, [...new TextEncoder().encode(s)]); },
  int(no, n) { return pb.field(no, 0, pb.varint(n)); },
  decode(buf) { // -> {field: [values]}: Uint8Array for length-delimited, BigInt for varints
    const out = {}; let i = 0;
    const read = () => { let r = 0n, s = 0n, b; do { b = buf[i++]; r |= BigInt(b & 0x7f) << s; s += 7n; } while (b & 0x80); return r; };
    while (i < buf.length) {
      const tag = Number(read()), no = tag >> 3, wire = tag & 7;
      let v;
      if (wire === 0) v = read();
      else if (wire === 2) { const n = Number(read()); v = buf.subarray(i, i + n); i += n; }
      else if (wire === 1) { v = buf.subarray(i, i + 8); i += 8; }
      else if (wire === 5) { v = buf.subarray(i, i + 4); i += 4; }
      else throw new Error("protobuf wire type " + wire);
      (out[no] ??= []).push(v);
    }
    return out;
  },
  text(v) { return v ? new TextDecoder().decode(v) : ""; },
};

// rerun.viewer_control.v1alpha1 (rerun 0.41): ViewerControlRequest.set_time_cursor = 6,
// SetTimeCursorRequest{timeline = 2 (Timeline{name = 1}), time = 3 (TimelineTime{time = 1}),
// play_state = 5 (PAUSED = 1)}; GetStateResponse{active_store_id = 2, recordings = 3};
// ViewerRecording{store_id = 1, current_time = 3 (TimeCursor{timeline = 1, time = 3})}.
function setTimeRequest(timeline, frame) {
  const req = [...pb.bytes(2, pb.str(1, timeline)), ...pb.bytes(3, pb.int(1, frame)), ...pb.int(5, 1)];
  return new Uint8Array(pb.bytes(6, req));
}

function readViewerTime(handle) {
  const state = pb.decode(handle.viewer_state());
  const active = pb.text(state[2]?.[0]);
  for (const rec of state[3] ?? []) {
    const r = pb.decode(rec);
    if (pb.text(r[1]?.[0]) !== active) continue;
    const cursor = r[3] ? pb.decode(r[3][0]) : {};
    const timeline = cursor[1] ? pb.text(pb.decode(cursor[1][0])[1]?.[0]) : null;
    // proto3 leaves a zero out: a cursor whose time message is empty is at 0
    const time = cursor[3] ? (pb.decode(cursor[3][0])[1]?.[0] ?? 0n) : undefined;
    return { store_id: active, timeline, time: time === undefined ? null : Number(time) };
  }
  return { store_id: active || null, timeline: null, time: null };
}

// GetStateResponse.views = 5: ViewerView{view_id = 1, class = 2, name = 3}.
function readViews(handle) {
  return (pb.decode(handle.viewer_state())[5] ?? []).map((v) => {
    const d = pb.decode(v);
    return { id: pb.text(d[1]?.[0]), cls: pb.text(d[2]?.[0]), name: pb.text(d[3]?.[0]) };
  });
}

// get_blueprint = 12 (empty: what is on screen) -> GetBlueprintResponse{json = 2, store_id = 3};
// set_blueprint = 14: SetBlueprintRequest{json = 2, recording = 3 (RecordingBlueprintTarget{store_id = 1}),
// mode = 5 (PARTIAL = 2: only the fields given change)}.
async function readBlueprint(handle) {
  const r = pb.decode(pb.decode(await handle.viewer_control(new Uint8Array(pb.bytes(12, []))))[12][0]);
  return { json: JSON.parse(pb.text(r[2]?.[0]) || "{}"), store_id: pb.text(r[3]?.[0]) };
}

async function writeBlueprint(handle, store_id, json) {
  const req = [...pb.str(2, JSON.stringify(json)), ...pb.bytes(3, pb.str(1, store_id)), ...pb.int(5, 2)];
  await handle.viewer_control(new Uint8Array(pb.bytes(14, req)));
}

// The tab container on screen that holds view `id`: walked from the viewport's root, so the
// entities an earlier layout left behind in the blueprint store do not count.
function tabsHolding(bp, id) {
  const slash = (p) => (p.startsWith("/") ? p : "/" + p);
  const root = bp["/viewport"]?.ViewportBlueprint?.root_container;
  const todo = root ? ["/container/" + root] : [];
  while (todo.length) {
    const path = todo.pop(), c = bp[path]?.ContainerBlueprint;
    if (!c) continue;
    const contents = (c.contents ?? []).map(slash);
    if (c.container_kind === "Tabs" && contents.includes("/view/" + id)) return path;
    todo.push(...contents.filter((x) => x.startsWith("/container/")));
  }
  return null;
}

// save_screenshot = 5: SaveScreenshotRequest{view_id = 1, max_size = 3} -> SaveScreenshotResponse{png = 1}.
// A picture is "video" when most of it is not one colour: boxes on a blank frame, or the grey of a
// frame still decoding, are.
async function viewShowsPicture(handle, viewId) {
  const r = pb.decode(await handle.viewer_control(new Uint8Array(pb.bytes(5, [...pb.str(1, viewId), ...pb.int(3, 96)]))));
  const png = pb.decode(r[5][0])[1]?.[0];
  if (!png) return false;
  const bitmap = await createImageBitmap(new Blob([png], { type: "image/png" }));
  const canvas = new OffscreenCanvas(bitmap.width, bitmap.height);
  const ctx = canvas.getContext("2d");
  ctx.drawImage(bitmap, 0, 0);
  const px = ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
  const counts = new Map();
  for (let i = 0; i < px.length; i += 4) {
    const key = (px[i] >> 4) << 8 | (px[i + 1] >> 4) << 4 | (px[i + 2] >> 4);
    counts.set(key, (counts.get(key) ?? 0) + 1);
  }
  return Math.max(...counts.values()) < 0.6 * (px.length / 4);
}

// --- the viewer ---
const cv = { handle: null, ready: false, error: null, log: [] };
window.collabviz = cv;

function loadScript(src) {
  return new Promise((ok, fail) => {
    const s = document.createElement("script");
    s.src = src; s.onload = ok; s.onerror = () => fail(new Error("cannot load " + src));
    document.head.append(s);
  });
}

async function startViewer(cfg) {
  const pane = document.getElementById("viewer");
  if (!cfg.grpc_url) {
    pane.querySelector(".note").textContent = "no Rerun viewer (started with --no-viewer)";
    document.getElementById("video-note").hidden = true;
    return;
  }
  try {
    await loadScript(withSecret("rerun/re_viewer.js"));
    await wasm_bindgen({ module_or_path: withSecret("rerun/re_viewer_bg.wasm") });
    const handle = new wasm_bindgen.WebHandle({
      url: [cfg.grpc_url], manifest_url: null, render_backend: null, video_decoder: null,
      hide_welcome_screen: true, enable_history: false, notebook: false, persist: false,
      fallback_token: null, theme: null,
    });
    const canvas = document.createElement("canvas");
    canvas.id = "viewer-canvas";
    pane.append(canvas);
    await handle.start(canvas);
    // room for the views: the blueprint tree and the selection panel start collapsed (one click opens them)
    for (const panel of ["blueprint", "selection"]) handle.override_panel_state(panel, "collapsed");
    pane.querySelector(".note").remove();
    cv.handle = handle; cv.ready = true;
    cv.watchVideo();
  } catch (err) {
    cv.error = String(err);
    pane.querySelector(".note").textContent = "the Rerun viewer did not start: " + err;
  }
}

cv.viewerTime = () => (cv.handle ? readViewerTime(cv.handle) : null);
cv.views = () => (cv.handle ? readViews(cv.handle) : []);

// Bring sentence n's tree tab to the front (a partial blueprint write of that Tabs container's
// active_tab). A layout still arriving may not have the tab yet: try again for a few seconds.
cv.showSentence = async (n) => {
  if (!cv.handle) return false;
  for (let attempt = 0; attempt < 30; attempt++) {
    try {
      const view = cv.views().find((v) => v.name === `[${n}] tree`);
      if (view) {
        const bp = await readBlueprint(cv.handle);
        const tabs = tabsHolding(bp.json, view.id);
        if (tabs) {
          await writeBlueprint(cv.handle, bp.store_id, { [tabs]: { ContainerBlueprint: { active_tab: "/view/" + view.id } } });
          cv.shownSentence = n;
          return true;
        }
      }
    } catch (err) {
      cv.log.push(String(err && err.message || err));
    }
    await new Promise((ok) => setTimeout(ok, 200));
  }
  cv.shownSentence = null;   // no tab of its own (only the first few sentences have one)
  return false;
};

// "loading video…" over the viewer until its scene view shows a picture (a slow machine takes
// tens of seconds to decode the first frames, and again after a seek), at most `budget` seconds.
let videoWatch = 0;
cv.watchVideo = async (budget = 120) => {
  const note = document.getElementById("video-note");
  const mine = ++videoWatch;
  note.hidden = false;
  cv.videoShown = false;
  const until = performance.now() + budget * 1000;
  while (mine === videoWatch && performance.now() < until) {
    try {
      const scene = cv.views().find((v) => v.cls === "2D");
      if (scene && await viewShowsPicture(cv.handle, scene.id)) { cv.videoShown = true; break; }
    } catch (err) {
      cv.log.push(String(err && err.message || err));
    }
    await new Promise((ok) => setTimeout(ok, 1000));
  }
  if (mine === videoWatch) note.hidden = true;
};

cv.seek = async (frame) => {
  if (!cv.handle) return false;
  // The viewer answers once it has drawn a frame; a recording still arriving may not know the
  // timeline yet (INVALID_ARGUMENT): try again for a few seconds.
  for (let attempt = 0; attempt < 50; attempt++) {
    try {
      await cv.handle.viewer_control(setTimeRequest("frame", frame));
      return true;
    } catch (err) {
      cv.log.push(String(err && err.message || err));
      await new Promise((ok) => setTimeout(ok, 100));
    }
  }
  return false;
};

// --- results, explanations, navigation ---
let state = null;

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function renderResults() {
  const head = document.getElementById("verdict");
  const list = document.getElementById("sentences");
  head.innerHTML = state.header_html;
  list.replaceChildren(...state.sentences.map((s) => el("li", {},
    el("button", { class: "sentence" + (s.wrong ? " wrong" : ""), "data-index": String(s.index),
                   title: `frames ${s.start}–${s.end}`, onclick: () => post({ sentence: s.index }) },
       el("span", { class: "swatch", style: `background:${s.colour}`, title: s.wrong ? "not in the truth" : "its person's colour" }),
       el("span", { class: "n" }, `[${s.index}]`), " ", s.text,
       el("span", { class: "span" }, ` ${s.start}–${s.end}`)))));
  for (const m of state.missing) {
    list.append(el("li", {}, el("button", { class: "sentence missing", onclick: () => post({ missing: m.index }) },
      el("span", { class: "n" }, "missing"), " ", m.text)));
  }
  showFocus(state.focus);
}

function showFocus(focus) {
  const box = document.getElementById("explain");
  for (const b of document.querySelectorAll("button.sentence")) {
    b.classList.toggle("chosen", focus && focus.sentence !== null && b.dataset.index === String(focus.sentence));
  }
  const wrong = state ? state.sentences.filter((s) => s.wrong).length : 0;
  const missing = state ? state.missing.length : 0;
  const hint = (wrong ? `<p><b>${wrong} sentence(s) not in the truth</b> (red)` : "<p>") +
    (missing ? `${wrong ? ", " : "<b>"}${missing} expected sentence(s) missing${wrong ? "" : "</b>"}` : "") +
    (wrong || missing ? ". " : "") +
    "Choose a sentence: the viewer jumps to its first frame, and its chain of evidence shows here.</p>";
  box.innerHTML = focus ? focus.html : `<div class='hint'>${hint}</div>`;
}

async function post(body) {
  if (body.step && cv.handle) {
    const t = cv.viewerTime();
    if (t && t.time !== null) body.frame = t.time;
  }
  await request("focus", { method: "POST", body: JSON.stringify(body), headers: { "Content-Type": "application/json" } });
}

async function onFocus(focus) {
  if (!state || focus.generation !== state.generation) await refresh();
  state.focus = focus;
  showFocus(focus);
  if (focus.frame !== null && focus.frame !== undefined) {
    const ok = await cv.seek(focus.frame);
    document.getElementById("frame").textContent = ok ? `frame ${focus.frame}` : `frame ${focus.frame} (viewer not moved)`;
    if (ok) cv.watchVideo(30);   // a seek can show grey until the frames around it decode
    if (focus.sentence !== null && cv.shownSentence !== focus.sentence) await cv.showSentence(focus.sentence);
    const seen = ok ? cv.viewerTime() : null;
    if (seen && seen.store_id && focus.sentence !== null) {   // outline its hands and objects in that recording
      const body = { store_id: seen.store_id, generation: focus.generation, sentence: focus.sentence };
      cv.highlighted = await (await request("highlight", { method: "POST", body: JSON.stringify(body),
                                                         headers: { "Content-Type": "application/json" } })).json();
    }
  }
}

async function refresh() {
  state = await (await request("state.json")).json();
  renderResults();
}

// --- draggable dividers ---
// min/max: fractions of the parent; keep: pixels the other side keeps at least (the viser
// panel switches to its phone layout below 577 px, i.e. a 457 px crop box)
function divider(id, axis, target, min, max, keep = 0) {
  const bar = document.getElementById(id);
  bar.addEventListener("pointerdown", (down) => {
    bar.setPointerCapture(down.pointerId);
    document.body.classList.add("dragging");
    const move = (ev) => {
      const box = target.parentElement.getBoundingClientRect();
      const size = axis === "x" ? box.width : box.height;
      const frac = axis === "x" ? (ev.clientX - box.left) / box.width : (ev.clientY - box.top) / box.height;
      const top = Math.min(max, 1 - keep / size);
      target.style.flexBasis = (100 * Math.min(top, Math.max(min, frac))).toFixed(2) + "%";
    };
    const up = () => { bar.removeEventListener("pointermove", move); document.body.classList.remove("dragging"); };
    bar.addEventListener("pointermove", move);
    bar.addEventListener("pointerup", up, { once: true });
  });
}

window.addEventListener("keydown", (ev) => {
  if (ev.target.closest && ev.target.closest("input,textarea,select")) return;
  const steps = { "j": "next-sentence", "k": "previous-sentence", "n": "next-change", "p": "previous-change" };
  if (steps[ev.key]) post({ step: steps[ev.key] });
});

async function main() {
  const answer = await request("config.json");
  if (answer.status === 403) {   // opened without the printed address (or in a new tab)
    document.body.textContent = "Open the address collabviz printed (…/?token=…): it carries this run's secret.";
    return;
  }
  const cfg = await answer.json();
  document.getElementById("panel").src = cfg.panel_url;
  divider("split-x", "x", document.getElementById("viewer"), 0.3, 0.85, 463);
  divider("split-y", "y", document.getElementById("results"), 0.15, 0.85);
  for (const b of document.querySelectorAll("[data-step]")) b.addEventListener("click", () => post({ step: b.dataset.step }));
  const events = new EventSource(withSecret("events"));
  events.addEventListener("results", () => { cv.shownSentence = null; refresh(); });   // a new layout
  events.addEventListener("focus", (ev) => onFocus(JSON.parse(ev.data)));
  await refresh();
  await startViewer(cfg);
  // the first screen shows the clip (a reload: the chosen sentence), not the empty frame after
  // its end that "follow" lands on, playing
  if (cv.handle) {
    if (state && state.focus) await onFocus(state.focus); else await cv.seek(0);
  }
}
main();
