// lerobot-jiti annotator: Elegance Segment Annotator + Reward Validation Viewer (plain JS, no framework).
//
// The server owns the segments (validated, written atomically); this page edits one episode at a time and
// sends the episode's whole segment list on every change. Reload-safe: episode, frame and tab live in the URL
// hash; pending in/out marks and the undo history in localStorage.
"use strict";

const $ = (selector) => document.querySelector(selector);
const COLOURS = { elegant: "#2e9d5b", violation: "#d0453a", mark: "#7b4fd6", accent: "#1f5fbf", line: "#dfe2e6",
  returnLine: "#e07b12", stored: "#555" };

const state = {
  dataset: null,      // GET /api/dataset
  episode: null,      // GET /api/episodes/<e>
  frame: 0,
  playing: false,
  marks: { in: null, out: null },
  selected: null,     // index into state.episode.segments
  curves: null,
  gamma: 0.98,
  scheme: "segment",
  tab: "annotate",
  player: null,
};

// --- small helpers -----------------------------------------------------------------------------------------
async function api(method, url, body) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const response = await fetch(url, init);
  const payload = await response.json().catch(() => ({ error: `HTTP ${response.status}` }));
  if (!response.ok) {
    const error = new Error(payload.error || `HTTP ${response.status}`);
    error.status = response.status;
    throw error;
  }
  return payload;
}

let toastTimer = null;
function toast(message, isError = false) {
  const el = $("#toast");
  el.textContent = message;
  el.className = isError ? "error" : "";
  el.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { el.hidden = true; }, isError ? 8000 : 2500);
}

function setSaveStatus(text, isError = false) {
  const el = $("#save-status");
  el.textContent = text;
  el.classList.toggle("error", isError);
}

function storageKey(name) {
  return `jiti-annotator:${state.dataset.repo_id}:${state.dataset.segments_file}:${state.episode.episode}:${name}`;
}
function loadStored(name, fallback) {
  try { return JSON.parse(localStorage.getItem(storageKey(name))) ?? fallback; } catch { return fallback; }
}
function store(name, value) { localStorage.setItem(storageKey(name), JSON.stringify(value)); }

function readHash() {
  const params = new URLSearchParams(location.hash.slice(1));
  return { episode: params.get("episode"), frame: params.get("frame"), tab: params.get("tab") };
}
function writeHash() {
  if (!state.episode) return;
  const params = new URLSearchParams({ episode: state.episode.episode, frame: state.frame, tab: state.tab });
  history.replaceState(null, "", `#${params}`);
}

function clamp(value, low, high) { return Math.max(low, Math.min(high, value)); }
function episodeIndex() { return state.dataset.episodes.findIndex((e) => e.episode === state.episode.episode); }

// --- the synchronized player ---------------------------------------------------------------------------------
// Video cameras: frame f of the episode is shown at from_timestamp + (f + 0.5) / fps of its (shared) mp4.
// Image cameras: the stored frame is fetched from /api/frame. Playback runs on the first video's clock (or a
// timer for image-only datasets) and the other cameras follow it.
class Player {
  constructor(container, episode, cameras, fps, onFrame) {
    this.episode = episode;
    this.fps = fps;
    this.onFrame = onFrame;
    this.tiles = [];
    container.innerHTML = "";
    for (const camera of cameras) {
      const tile = document.createElement("div");
      tile.className = "camera";
      const name = document.createElement("div");
      name.className = "camera-name";
      name.textContent = camera.key.replace(/^observation\.images\./, "");
      let el;
      if (camera.kind === "video") {
        el = document.createElement("video");
        el.muted = true;
        el.preload = "auto";
        el.playsInline = true;
        el.src = episode.videos[camera.key].url;
      } else {
        el = document.createElement("img");
        el.alt = camera.key;
      }
      el.dataset.camera = camera.key;
      tile.append(el, name);
      container.append(tile);
      this.tiles.push({ key: camera.key, kind: camera.kind, el, span: episode.videos[camera.key] });
    }
    this.videos = this.tiles.filter((t) => t.kind === "video");
    this.images = this.tiles.filter((t) => t.kind === "image");
    this.timer = null;
  }

  frameTime(tile, frame) { return tile.span.from_timestamp + (frame + 0.5) / this.fps; }
  imageUrl(tile, frame) {
    return `/api/frame?episode=${this.episode.episode}&camera=${encodeURIComponent(tile.key)}&frame=${frame}`;
  }

  static once(el, event) { return new Promise((resolve) => el.addEventListener(event, resolve, { once: true })); }

  async seekVideo(tile, frame) {
    const video = tile.el;
    if (video.readyState < 1) await Player.once(video, "loadedmetadata");
    const target = this.frameTime(tile, frame);
    if (Math.abs(video.currentTime - target) < 1e-4 && video.readyState >= 2) return;
    const seeked = Player.once(video, "seeked");
    video.currentTime = target;
    await seeked;
  }

  async showImage(tile, frame) {
    const url = this.imageUrl(tile, frame);
    if (tile.el.getAttribute("src") === url && tile.el.complete) return;
    const loaded = new Promise((resolve) => {
      tile.el.onload = resolve;
      tile.el.onerror = resolve;
    });
    tile.el.src = url;
    await loaded;
  }

  async seek(frame) {
    await Promise.all([...this.videos.map((t) => this.seekVideo(t, frame)),
      ...this.images.map((t) => this.showImage(t, frame))]);
  }

  play(fromFrame) {
    const last = this.episode.length - 1;
    if (this.videos.length) {
      const master = this.videos[0];
      const step = (now, metadata) => {
        if (!this.playing) return;
        const frame = clamp(Math.round((metadata.mediaTime - master.span.from_timestamp) * this.fps), 0, last);
        for (const follower of this.videos.slice(1)) {
          const expected = this.frameTime(follower, frame);
          if (Math.abs(follower.el.currentTime - expected) > 1 / this.fps) follower.el.currentTime = expected;
        }
        for (const tile of this.images) this.showImage(tile, frame);
        if (frame >= last || master.el.currentTime >= master.span.to_timestamp - 0.5 / this.fps) {
          this.onFrame(last, true);
          return;
        }
        this.onFrame(frame, false);
        master.el.requestVideoFrameCallback(step);
      };
      this.playing = true;
      this.seek(fromFrame).then(() => {
        if (!this.playing) return;
        for (const tile of this.videos) tile.el.play();
        master.el.requestVideoFrameCallback(step);
      });
    } else {
      this.playing = true;
      let frame = fromFrame;
      this.timer = setInterval(() => {
        frame += 1;
        if (frame >= last) { this.onFrame(last, true); return; }
        for (const tile of this.images) this.showImage(tile, frame);
        this.onFrame(frame, false);
      }, 1000 / this.fps);
    }
  }

  pause() {
    this.playing = false;
    clearInterval(this.timer);
    for (const tile of this.videos) tile.el.pause();
  }
}

// --- frame navigation ---------------------------------------------------------------------------------------
let seekGeneration = 0;
async function goToFrame(frame) {
  if (!state.episode) return;
  if (state.playing) stopPlayback();
  state.frame = clamp(frame, 0, state.episode.length - 1);
  document.body.dataset.ready = "0";
  renderFrameInfo();
  const generation = ++seekGeneration;
  await state.player.seek(state.frame);
  if (generation === seekGeneration) {
    document.body.dataset.frame = String(state.frame);
    document.body.dataset.ready = "1";
    writeHash();
  }
}

function startPlayback() {
  if (state.frame >= state.episode.length - 1) state.frame = 0;
  state.playing = true;
  document.body.dataset.ready = "0";
  $("#play").textContent = "❚❚";
  state.player.play(state.frame);
}

function stopPlayback() {
  state.playing = false;
  state.player.pause();
  $("#play").textContent = "▶";
}

function onPlayerFrame(frame, ended) {
  state.frame = frame;
  renderFrameInfo();
  if (ended) {
    stopPlayback();
    goToFrame(frame);
  }
}

// --- segments editing ---------------------------------------------------------------------------------------
function currentCriteria() { return state.episode.task_preset.criteria.map((c) => c.name); }

function undoStack() { return loadStored("undo", []); }

async function saveSegments(segments, { recordUndo = true } = {}) {
  const previous = state.episode.segments;
  setSaveStatus("saving…");
  try {
    const saved = await api("PUT", `/api/episodes/${state.episode.episode}/segments`,
      { segments, revision: state.dataset.revision });
    if (recordUndo) store("undo", [...undoStack(), previous].slice(-100));
    state.episode.segments = saved.segments;
    state.dataset.revision = saved.revision;
    state.dataset.episodes[episodeIndex()] = saved.episode_row;
    setSaveStatus(`saved ${new Date().toLocaleTimeString()}`);
    renderEpisodeList();
    renderSegments();
    refreshCurves();
    return true;
  } catch (error) {
    setSaveStatus("not saved", true);
    toast(error.status === 409 ? `${error.message}` : `Not saved: ${error.message}`, true);
    return false;
  }
}

function formSegment(start, end) {
  const label = document.querySelector('input[name="label"]:checked').value;
  const segment = { start, end, label, criterion: $("#criterion").value };
  const note = $("#note").value.trim();
  if (note) segment.note = note;
  return segment;
}

function setLabel(label) {
  document.querySelector(`input[name="label"][value="${label}"]`).checked = true;
}

async function commitLabel(label) {
  setLabel(label);
  const { in: markIn, out: markOut } = state.marks;
  if (markIn !== null) {
    const other = markOut ?? state.frame;
    const segment = formSegment(Math.min(markIn, other), Math.max(markIn, other) + 1);
    if (await saveSegments([...state.episode.segments, segment])) {
      setMarks(null, null);
      $("#note").value = "";
      state.selected = state.episode.segments.findIndex((s) => s.start === segment.start && s.end === segment.end
        && s.label === segment.label);
      renderSegments();
    }
  } else if (state.selected !== null) {
    await updateSelected({ label });
  } else {
    toast("Mark the segment's first frame with I (and its last with O) before labelling it");
  }
}

async function updateSelected(changes) {
  const segments = state.episode.segments.map((s, i) => {
    if (i !== state.selected) return s;
    const edited = { ...s, ...changes };
    delete edited.labelled_by;  // edited by a person now: the server records this annotator
    return edited;
  });
  await saveSegments(segments);
}

async function deleteSegment(index) {
  const segments = state.episode.segments.filter((_, i) => i !== index);
  state.selected = null;
  await saveSegments(segments);
}

async function undo() {
  const stack = undoStack();
  if (!stack.length) { toast("Nothing to undo in this episode"); return; }
  const previous = stack.pop();
  state.selected = null;
  if (await saveSegments(previous, { recordUndo: false })) store("undo", stack);
}

function setMarks(markIn, markOut) {
  state.marks = { in: markIn, out: markOut };
  store("marks", state.marks);
  renderFrameInfo();
}

function cycleCriterion() {
  const names = currentCriteria();
  const select = $("#criterion");
  select.value = names[(names.indexOf(select.value) + 1) % names.length];
  renderCriterionHelp();
  if (state.selected !== null) updateSelected({ criterion: select.value });
}

// --- episodes -----------------------------------------------------------------------------------------------
async function loadEpisode(episode, frame = 0) {
  if (state.playing) stopPlayback();
  document.body.dataset.ready = "0";
  state.episode = await api("GET", `/api/episodes/${episode}`);
  state.dataset.revision = state.episode.revision;
  state.selected = null;
  state.marks = loadStored("marks", { in: null, out: null });
  state.player = new Player($("#cameras"), state.episode, state.dataset.cameras, state.dataset.fps, onPlayerFrame);
  document.body.dataset.episode = String(episode);
  renderTask();
  renderEpisodeList();
  renderSegments();
  await refreshCurves();
  await goToFrame(frame);
}

function gotoEpisodeOffset(offset, unlabelledOnly = false) {
  const episodes = state.dataset.episodes;
  let i = episodeIndex();
  for (let step = 0; step < episodes.length; step += 1) {
    i += offset;
    if (i < 0 || i >= episodes.length) { toast(unlabelledOnly ? "No more unlabelled episodes" : "No more episodes"); return; }
    if (!unlabelledOnly || !episodes[i].labelled) { loadEpisode(episodes[i].episode); return; }
  }
}

// --- rendering ----------------------------------------------------------------------------------------------
function renderEpisodeList() {
  const list = $("#episodes");
  list.innerHTML = "";
  for (const row of state.dataset.episodes) {
    const item = document.createElement("li");
    item.dataset.episode = row.episode;
    item.classList.toggle("labelled", row.labelled);
    item.classList.toggle("no-elegant", row.labelled && row.elegant_frames === 0);
    item.classList.toggle("current", state.episode && row.episode === state.episode.episode);
    item.title = `${row.task} (${row.length} frames)`;
    item.innerHTML = `<span class="dot"></span><span class="title"></span><span class="count"></span>`;
    item.querySelector(".title").textContent = `${row.episode} · ${row.title}`;
    item.querySelector(".count").textContent = row.labelled ? `${row.segments} seg` : `${row.length} fr`;
    item.addEventListener("click", () => loadEpisode(row.episode));
    list.append(item);
  }
  const labelled = state.dataset.episodes.filter((e) => e.labelled).length;
  $("#episode-progress").textContent = `${labelled} / ${state.dataset.episodes.length} episodes labelled`;
  list.querySelector("li.current")?.scrollIntoView({ block: "nearest" });
}

function renderTask() {
  const preset = state.episode.task_preset;
  $("#task-title").textContent = preset.title;
  $("#task-instruction").textContent = state.episode.task;
  $("#task-itc").textContent = preset.itc;
  const select = $("#criterion");
  const previous = select.value;
  select.innerHTML = "";
  for (const criterion of preset.criteria) {
    const option = document.createElement("option");
    option.value = criterion.name;
    option.textContent = criterion.name;
    select.append(option);
  }
  if (currentCriteria().includes(previous)) select.value = previous;
  renderCriterionHelp();
}

function renderCriterionHelp() {
  const criterion = state.episode.task_preset.criteria.find((c) => c.name === $("#criterion").value);
  $("#criterion-help").textContent = criterion ? criterion.description : "";
}

function renderSegments() {
  const list = $("#segments");
  list.innerHTML = "";
  if (!state.episode.segments.length) {
    list.innerHTML = '<li class="empty">No segments yet: this episode is unlabelled.</li>';
  }
  state.episode.segments.forEach((segment, index) => {
    const item = document.createElement("li");
    item.className = segment.label;
    item.classList.toggle("selected", index === state.selected);
    item.dataset.start = segment.start;
    item.dataset.end = segment.end;
    item.dataset.label = segment.label;
    item.innerHTML = '<span class="swatch"></span><div><div class="range"></div><div class="meta"></div></div>'
      + '<button title="Remove (Delete)">×</button>';
    item.querySelector(".range").textContent =
      `${segment.start}–${segment.end - 1}  (${segment.end - segment.start} frames)  ${segment.label}`;
    item.querySelector(".meta").textContent = [segment.criterion, segment.note, segment.labelled_by]
      .filter(Boolean).join(" · ");
    item.addEventListener("click", () => selectSegment(index));
    item.querySelector("button").addEventListener("click", (event) => { event.stopPropagation(); deleteSegment(index); });
    list.append(item);
  });
  renderTimeline();
  renderEpisodeStats();
}

function selectSegment(index) {
  state.selected = index;
  const segment = state.episode.segments[index];
  if (segment.criterion && currentCriteria().includes(segment.criterion)) $("#criterion").value = segment.criterion;
  renderCriterionHelp();
  renderSegments();
  goToFrame(segment.start);
}

function renderFrameInfo() {
  const seconds = (state.frame / state.dataset.fps).toFixed(2);
  $("#frame-label").textContent = `frame ${state.frame} / ${state.episode.length - 1}  ·  ${seconds} s`;
  const { in: markIn, out: markOut } = state.marks;
  let marks = "";
  if (markIn !== null) {
    const other = markOut ?? state.frame;
    marks = `in ${markIn} · out ${markOut ?? "—"} → frames ${Math.min(markIn, other)}–${Math.max(markIn, other)}`;
  }
  $("#marks-label").textContent = marks;
  renderTimeline();
  renderCurves();
}

function fitCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const width = canvas.clientWidth;
  const height = canvas.clientHeight;
  if (canvas.width !== Math.round(width * ratio) || canvas.height !== Math.round(height * ratio)) {
    canvas.width = Math.round(width * ratio);
    canvas.height = Math.round(height * ratio);
  }
  const context = canvas.getContext("2d");
  context.setTransform(ratio, 0, 0, ratio, 0, 0);
  context.clearRect(0, 0, width, height);
  return { context, width, height };
}

const PAD = 8;  // horizontal padding shared by the timeline and the curves, so their frames line up
function frameX(frame, width) { return PAD + (frame + 0.5) * (width - 2 * PAD) / state.episode.length; }
function xFrame(x, width) {
  return clamp(Math.floor((x - PAD) / (width - 2 * PAD) * state.episode.length), 0, state.episode.length - 1);
}

function renderTimeline() {
  if (!state.episode) return;
  const { context: ctx, width, height } = fitCanvas($("#timeline"));
  const n = state.episode.length;
  const cell = (width - 2 * PAD) / n;
  ctx.fillStyle = "#eef0f3";
  ctx.fillRect(PAD, 8, width - 2 * PAD, 26);
  state.episode.segments.forEach((segment, index) => {
    const x = PAD + segment.start * cell;
    const w = (segment.end - segment.start) * cell;
    ctx.fillStyle = COLOURS[segment.label];
    ctx.globalAlpha = 0.8;
    ctx.fillRect(x, 8, w, 26);
    ctx.globalAlpha = 1;
    if (index === state.selected) {
      ctx.strokeStyle = "#111";
      ctx.lineWidth = 2;
      ctx.strokeRect(x + 1, 9, w - 2, 24);
    }
    if (w > 60) {
      ctx.fillStyle = "#fff";
      ctx.font = "11px system-ui";
      ctx.fillText(segment.criterion || segment.label, x + 4, 25);
    }
  });
  const { in: markIn, out: markOut } = state.marks;
  if (markIn !== null) {
    const other = markOut ?? state.frame;
    const start = Math.min(markIn, other);
    const end = Math.max(markIn, other) + 1;
    ctx.fillStyle = COLOURS.mark;
    ctx.globalAlpha = 0.25;
    ctx.fillRect(PAD + start * cell, 4, (end - start) * cell, 34);
    ctx.globalAlpha = 1;
    ctx.fillRect(PAD + markIn * cell, 4, 2, 34);
    if (markOut !== null) ctx.fillRect(PAD + (markOut + 1) * cell - 2, 4, 2, 34);
  }
  ctx.fillStyle = "#6b7480";
  ctx.font = "10px system-ui";
  const tick = [1, 5, 10, 25, 50, 100, 250, 500, 1000].find((t) => t * cell >= 40) || 1000;
  for (let f = 0; f < n; f += tick) {
    const x = PAD + f * cell;
    ctx.fillRect(x, 36, 1, 5);
    ctx.fillText(String(f), x + 2, 51);
  }
  const x = frameX(state.frame, width);
  ctx.fillStyle = COLOURS.accent;
  ctx.fillRect(x - 1, 0, 2, height);
}

async function refreshCurves() {
  if (!state.episode) return;
  try {
    state.curves = await api("GET", `/api/curves?episode=${state.episode.episode}&gamma=${state.gamma}&scheme=${state.scheme}`);
  } catch (error) {
    toast(error.message, true);
  }
  renderCurves();
  renderEpisodeStats();
}

function renderCurves() {
  if (!state.curves || !state.episode) return;
  const { context: ctx, width, height } = fitCanvas($("#curves"));
  const { reward, mc_return: returns, stored_reward: storedReward, stored_mc_return: storedReturn } = state.curves;
  const top = 10;
  const bottom = height - 18;
  const maxReturn = Math.max(1e-6, ...returns, ...(storedReturn || []));
  const yReward = (r) => bottom - r * (bottom - top) * 0.45;
  const yReturn = (g) => bottom - (g / maxReturn) * (bottom - top);
  const cell = (width - 2 * PAD) / state.episode.length;
  ctx.fillStyle = "rgba(31, 95, 191, 0.35)";
  reward.forEach((r, f) => { if (r > 0) ctx.fillRect(PAD + f * cell, yReward(r), cell, bottom - yReward(r)); });
  const line = (values, colour, dashed, y) => {
    ctx.beginPath();
    ctx.setLineDash(dashed ? [4, 3] : []);
    values.forEach((v, f) => { const x = frameX(f, width); if (f) ctx.lineTo(x, y(v)); else ctx.moveTo(x, y(v)); });
    ctx.strokeStyle = colour;
    ctx.lineWidth = dashed ? 1 : 2;
    ctx.stroke();
    ctx.setLineDash([]);
  };
  if (storedReward) line(storedReward, COLOURS.stored, true, yReward);
  line(returns, COLOURS.returnLine, false, yReturn);
  if (storedReturn) line(storedReturn, COLOURS.stored, true, yReturn);
  ctx.fillStyle = "#6b7480";
  ctx.font = "10px system-ui";
  ctx.fillText(`return (max ${maxReturn.toFixed(2)})`, PAD + 2, top + 2);
  ctx.fillText("reward", PAD + 2, bottom - 2);
  ctx.fillStyle = COLOURS.accent;
  ctx.fillRect(frameX(state.frame, width) - 1, 0, 2, height);
  const f = state.frame;
  let readout = `frame ${f}: reward ${reward[f]}, return ${returns[f].toFixed(3)}`;
  if (storedReward) readout += `  ·  dataset column: reward ${storedReward[f]}, return ${storedReturn[f].toFixed(3)}`;
  $("#curves-readout").textContent = readout;
}

function renderEpisodeStats() {
  if (!state.curves || !state.episode) return;
  const { reward, mc_return: returns, stored_reward: storedReward } = state.curves;
  const rows = [
    ["frames", state.episode.length],
    ["rewarded frames", reward.filter((r) => r > 0).length],
    ["return at frame 0", returns[0].toFixed(3)],
    ["elegant segments", state.episode.segments.filter((s) => s.label === "elegant").length],
    ["violations", state.episode.segments.filter((s) => s.label === "violation").length],
  ];
  if (storedReward) {
    const differing = reward.filter((r, i) => r !== storedReward[i]).length;
    rows.push(["frames differing from the dataset's next.reward", differing]);
  }
  $("#episode-stats").innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join("");
}

// --- dataset summary ----------------------------------------------------------------------------------------
async function renderSummary() {
  let summary;
  try {
    summary = await api("GET", `/api/summary?gamma=${state.gamma}&scheme=${state.scheme}`);
  } catch (error) {
    toast(error.message, true);
    return;
  }
  const t = summary.totals;
  const violations = Object.entries(t.violations_by_criterion).map(([k, v]) => `${k} ${v}`).join(", ") || "none";
  $("#summary-totals").textContent = `${t.labelled_episodes} / ${t.episodes} episodes labelled · ${t.elegant_episodes} `
    + `with an elegant segment · ${t.rewarded_frames} / ${t.frames} frames rewarded (${(100 * t.rewarded_fraction).toFixed(1)} %)`
    + ` · violations: ${violations} · γ = ${t.gamma}, ${t.reward_scheme} rewards`;
  const { context: ctx, width, height } = fitCanvas($("#summary-chart"));
  const rows = summary.episodes;
  const maxReturn = Math.max(1e-6, ...rows.map((r) => r.return_at_start));
  const barWidth = (width - 2 * PAD) / Math.max(rows.length, 1);
  rows.forEach((row, i) => {
    const h = (row.return_at_start / maxReturn) * (height - 30);
    ctx.fillStyle = row.elegant_segments ? COLOURS.elegant : row.labelled ? COLOURS.violation : "#b9bfc6";
    ctx.fillRect(PAD + i * barWidth + 1, height - 16 - h, Math.max(barWidth - 2, 1), Math.max(h, 1));
    if (barWidth > 14 || i % Math.ceil(14 / barWidth) === 0) {
      ctx.fillStyle = "#6b7480";
      ctx.font = "10px system-ui";
      ctx.fillText(String(row.episode), PAD + i * barWidth + 1, height - 4);
    }
  });
  ctx.fillStyle = "#6b7480";
  ctx.fillText(`return at frame 0 (max ${maxReturn.toFixed(2)}); green: elegant segment, red: violations only, grey: unlabelled`, PAD, 12);
  const table = $("#summary-table");
  table.innerHTML = "<tr><th>episode</th><th>task</th><th>frames</th><th>elegant segments</th><th>violations</th>"
    + "<th>rewarded frames</th><th>return at frame 0</th></tr>";
  for (const row of rows) {
    const tr = document.createElement("tr");
    tr.className = "episode-row";
    tr.innerHTML = `<td class="num">${row.episode}</td><td></td><td class="num">${row.length}</td>`
      + `<td class="num">${row.elegant_segments}</td><td class="num">${row.violations}</td>`
      + `<td class="num">${row.rewarded_frames}</td><td class="num">${row.return_at_start.toFixed(3)}</td>`;
    tr.children[1].textContent = row.task + (row.labelled ? "" : "  (unlabelled)");
    tr.addEventListener("click", () => { setTab("annotate"); loadEpisode(row.episode); });
    table.append(tr);
  }
}

// --- tabs, export -------------------------------------------------------------------------------------------
function setTab(tab) {
  state.tab = tab;
  document.body.classList.remove("tab-annotate", "tab-rewards", "tab-dataset");
  document.body.classList.add(`tab-${tab}`);
  for (const button of document.querySelectorAll("#tabs button")) button.classList.toggle("active", button.dataset.tab === tab);
  $("#episode-view").hidden = tab === "dataset";
  $("#dataset-view").hidden = tab !== "dataset";
  $("#annotate-panel").hidden = tab !== "annotate";
  $("#rewards-panel").hidden = tab !== "rewards";
  if (tab === "dataset") renderSummary(); else { renderTimeline(); renderCurves(); }
  writeHash();
}

function renderExportWarning() {
  const unlabelled = state.dataset.episodes.filter((e) => !e.labelled).length;
  $("#export-warning").textContent = unlabelled
    ? `${unlabelled} of ${state.dataset.episodes.length} episodes have no segments: all their rewards will be 0.` : "";
}

async function exportDataset() {
  const result = $("#export-result");
  result.className = "small";
  result.textContent = "exporting…";
  try {
    const out = await api("POST", "/api/export", { output_root: $("#export-root").value.trim(),
      reward_scheme: $("#export-scheme").value });
    result.className = "small ok";
    result.textContent = `Wrote ${out.output_root}: ${out.rewarded_frames} rewarded frames from ${out.segments} segments `
      + `(${out.reward_scheme} rewards). Train with --dataset.root=${out.output_root}`;
  } catch (error) {
    result.className = "small error";
    result.textContent = error.message;
  }
}

// --- keyboard -----------------------------------------------------------------------------------------------
function onKey(event) {
  const target = event.target;
  if (target.matches("input[type=text], input[type=number], select, textarea")) {
    if (event.key === "Escape" || event.key === "Enter") target.blur();
    return;
  }
  if (!state.episode || state.tab === "dataset" && !["?", "Escape"].includes(event.key)) return;
  const step = event.shiftKey ? 10 : 1;
  const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
  const actions = {
    " ": () => (state.playing ? (stopPlayback(), goToFrame(state.frame)) : startPlayback()),
    ArrowRight: () => goToFrame(state.frame + step),
    ArrowLeft: () => goToFrame(state.frame - step),
    ".": () => goToFrame(state.frame + 1),
    ",": () => goToFrame(state.frame - 1),
    Home: () => goToFrame(0),
    End: () => goToFrame(state.episode.length - 1),
    i: () => setMarks(state.frame, state.marks.out !== null && state.marks.out < state.frame ? null : state.marks.out),
    o: () => (state.marks.in === null ? toast("Mark in (I) first") : setMarks(state.marks.in, state.frame)),
    1: () => commitLabel("elegant"),
    0: () => commitLabel("violation"),
    c: () => cycleCriterion(),
    n: () => gotoEpisodeOffset(1, event.shiftKey),
    p: () => gotoEpisodeOffset(-1),
    u: () => undo(),
    z: () => (event.ctrlKey || event.metaKey) && undo(),
    Delete: () => state.selected !== null && deleteSegment(state.selected),
    Backspace: () => state.selected !== null && deleteSegment(state.selected),
    Escape: () => { $("#help").hidden = true; state.selected = null; setMarks(null, null); renderSegments(); },
    "?": () => { $("#help").hidden = !$("#help").hidden; },
  };
  const action = actions[key];
  if (!action || (event.ctrlKey && key !== "z")) return;
  event.preventDefault();
  action();
}

// --- start --------------------------------------------------------------------------------------------------
function bindControls() {
  document.addEventListener("keydown", onKey);
  for (const button of document.querySelectorAll("#tabs button")) button.addEventListener("click", () => setTab(button.dataset.tab));
  $("#help-button").addEventListener("click", () => { $("#help").hidden = !$("#help").hidden; });
  $("#help").addEventListener("click", () => { $("#help").hidden = true; });
  $("#play").addEventListener("click", () => onKey({ key: " ", target: document.body, preventDefault() {} }));
  $("#first-frame").addEventListener("click", () => goToFrame(0));
  $("#last-frame").addEventListener("click", () => goToFrame(state.episode.length - 1));
  $("#prev-frame").addEventListener("click", () => goToFrame(state.frame - 1));
  $("#next-frame").addEventListener("click", () => goToFrame(state.frame + 1));
  $("#undo").addEventListener("click", undo);
  $("#export").addEventListener("click", exportDataset);
  $("#criterion").addEventListener("change", () => {
    renderCriterionHelp();
    if (state.selected !== null) updateSelected({ criterion: $("#criterion").value });
  });
  $("#note").addEventListener("change", () => {
    if (state.selected !== null) updateSelected({ note: $("#note").value.trim() });
  });
  $("#gamma").addEventListener("change", () => {
    const gamma = Number($("#gamma").value);
    if (!(gamma > 0 && gamma <= 1)) { toast("γ must be in (0, 1]", true); $("#gamma").value = state.gamma; return; }
    state.gamma = gamma;
    if (state.tab === "dataset") renderSummary(); else refreshCurves();
  });
  $("#scheme").addEventListener("change", () => {
    state.scheme = $("#scheme").value;
    if (state.tab === "dataset") renderSummary(); else refreshCurves();
  });
  $("#timeline").addEventListener("mousedown", (event) => {
    const canvas = $("#timeline");
    const frame = xFrame(event.offsetX, canvas.clientWidth);
    const hit = event.offsetY < 36 ? state.episode.segments.findIndex((s) => s.start <= frame && frame < s.end) : -1;
    if (hit >= 0) { selectSegment(hit); return; }
    goToFrame(frame);
    const move = (e) => goToFrame(xFrame(e.offsetX, canvas.clientWidth));
    canvas.addEventListener("mousemove", move);
    window.addEventListener("mouseup", () => canvas.removeEventListener("mousemove", move), { once: true });
  });
  window.addEventListener("resize", () => { renderTimeline(); renderCurves(); });
}

async function start() {
  bindControls();
  try {
    state.dataset = await api("GET", "/api/dataset");
  } catch (error) {
    setSaveStatus(`cannot reach the annotator server: ${error.message}`, true);
    return;
  }
  const d = state.dataset;
  $("#dataset-name").textContent = `${d.repo_id} · ${d.episodes.length} episodes · ${d.fps} fps`
    + (d.preset ? ` · preset ${d.preset.name}` : "");
  $("#segments-file").textContent = `segments file: ${d.segments_file}`;
  state.gamma = d.gamma;
  state.scheme = d.reward_scheme;
  $("#gamma").value = d.gamma;
  for (const select of [$("#scheme"), $("#export-scheme")]) {
    select.innerHTML = d.reward_schemes.map((s) => `<option value="${s}">${s}</option>`).join("");
    select.value = d.reward_scheme;
  }
  $("#export-root").value = d.export_root;
  setSaveStatus(d.segments_origin === "file" ? "segments loaded" : d.segments_origin === "dataset"
    ? "starting from the dataset's own labels" : "new segments file");
  const hash = readHash();
  const known = d.episodes.some((e) => String(e.episode) === hash.episode);
  const episode = known ? Number(hash.episode) : d.episodes[0].episode;
  setTab(["annotate", "rewards", "dataset"].includes(hash.tab) ? hash.tab : "annotate");
  await loadEpisode(episode, known ? Number(hash.frame) || 0 : 0);
  renderExportWarning();
  const observer = new MutationObserver(renderExportWarning);
  observer.observe($("#episodes"), { childList: true });
}

start();
