// The texsearch browser client: shows the screens the server asks for and
// sends every frame, pointer and key event, timestamped on the page's
// performance.now() clock, to the server, which replays them through the
// same trial state machine as the lab presenter (src/online/replay.rs).
//
// The client decides nothing that is recorded. It anticipates one thing: the
// stimulus appears on the next frame after an accepted calibration click
// (the server's calibration screen says which stimulus follows), so the
// search does not wait for a network round trip. Everything else follows
// the server's answers. Unacknowledged events are kept in localStorage and
// sent again after a dropped connection or a reload.
"use strict";

(function () {
  const canvas = document.getElementById("canvas");
  const ctx = canvas.getContext("2d", { alpha: false, colorSpace: "srgb" });
  const pageEl = document.getElementById("page");
  const textEl = document.getElementById("text");
  const noticeEl = document.getElementById("notice");
  // The page's own words, in the study's language: the server writes them
  // into the page ([texts] of the experiment; src/experiment/texts.rs,
  // ClientWords). Every other word comes with the screens.
  const T = JSON.parse(document.getElementById("texts").textContent);
  const FLUSH_MS = 200;
  const MAX_BATCH = 1500;

  const state = {
    token: null,
    tab: null,
    run: null,
    config: null,
    screen: null, // the ScreenMessage drawn from the next frame on
    screenCause: 0, // event number after which the client switched to it
    framesOfScreen: 0,
    drawnKey: null,
    events: [], // unacknowledged, numbered from `first`
    first: 0,
    nextSeq: 0,
    // The number of the first frame event that drew the end screen.
    endSeq: null,
    inFlight: false,
    finished: false,
    stopped: false,
    images: new Map(),
    wasFullscreen: false,
    refreshHz: 60,
    lastFlush: 0,
    retryMs: 250,
    outcomeUrl: null,
    mismatchResets: 0,
  };
  // For tests and for the curious: what the client is doing.
  window.texsearch = state;

  function setState(s) {
    document.body.dataset.state = s;
  }

  function randomId() {
    const b = new Uint8Array(16);
    crypto.getRandomValues(b);
    return Array.from(b, (x) => x.toString(16).padStart(2, "0")).join("");
  }

  function show(id) {
    for (const el of ["start", "loading", "text"]) {
      document.getElementById(el).hidden = el !== id;
    }
    pageEl.classList.toggle("hidden", id === null);
    // A new page starts at its top, whatever the last one was scrolled to.
    pageEl.scrollTop = 0;
  }

  function notice(message) {
    noticeEl.textContent = message || "";
    noticeEl.hidden = !message;
  }

  // `template` with each {name} of `values` filled in.
  function fill(template, values) {
    return template.replace(/\{([a-z_]+)\}/g, (all, name) => (name in values ? String(values[name]) : all));
  }

  // What the page says when the server refused a request: the study's
  // words for the refusal's code (the server's own message is for
  // people reading the protocol, in English).
  function refusal(json) {
    const words = {
      other_tab: T.other_tab,
      duplicate: T.enrolled_already,
      unknown_token: T.unknown_link,
      budget: T.over_budget,
    };
    return words[json.error] || T.error;
  }

  function stop(message, s) {
    state.stopped = true;
    setState(s || "stopped");
    document.body.dataset.screen = "";
    renderText({ title: null, paragraphs: [message] });
    show("text");
  }

  // --- storage of unacknowledged events -------------------------------------

  function pendingKey() {
    return "texsearch-pending:" + state.token;
  }

  function savePending() {
    try {
      if (state.events.length === 0) {
        localStorage.removeItem(pendingKey());
      } else {
        localStorage.setItem(
          pendingKey(),
          JSON.stringify({ run: state.run, tab: state.tab, first: state.first, events: state.events }),
        );
      }
    } catch (e) {
      // Storage full or disabled: the events are still kept in memory.
    }
  }

  async function post(path, body) {
    const response = await fetch(path, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body),
      cache: "no-store",
      credentials: "omit",
    });
    let json = null;
    try {
      json = await response.json();
    } catch (e) {
      json = { error: "server", message: "unreadable answer" };
    }
    return { status: response.status, json };
  }

  // Events a previous page of this tab left unacknowledged: the server still
  // holds that run (same tab), so they are applied before the new run opens.
  async function sendLeftovers() {
    let pending = null;
    try {
      pending = JSON.parse(localStorage.getItem(pendingKey()) || "null");
    } catch (e) {
      pending = null;
    }
    if (!pending || !pending.run || pending.tab !== state.tab || !Array.isArray(pending.events)) {
      return;
    }
    for (let attempt = 0; attempt < 20; attempt++) {
      try {
        let first = pending.first;
        let events = pending.events;
        while (events.length > 0) {
          const batch = events.slice(0, MAX_BATCH);
          const r = await post("/api/events", { token: state.token, tab: state.tab, run: pending.run, first, events: batch });
          if (r.status !== 200) {
            break; // run gone or refused: nothing more can be applied
          }
          const done = r.json.acked - first;
          events = events.slice(Math.max(done, 0));
          first = r.json.acked;
          if (done <= 0) break;
        }
        break;
      } catch (e) {
        await new Promise((resolve) => setTimeout(resolve, 250 * (attempt + 1)));
      }
    }
    localStorage.removeItem(pendingKey());
  }

  // --- enrolment and opening ---------------------------------------------

  async function findToken() {
    const m = location.pathname.match(/^\/s\/([A-Za-z0-9_-]{1,128})$/);
    if (m) return m[1];
    if (location.pathname !== "/join") return null;
    const key = "texsearch-token:" + location.host;
    const kept = localStorage.getItem(key);
    if (kept) {
      history.replaceState(null, "", "/s/" + kept);
      return kept;
    }
    const params = {};
    for (const [k, v] of new URLSearchParams(location.search)) params[k] = v;
    let r = await post("/api/enrol", { params });
    // Many enrolments at once: wait a moment and try again.
    for (let attempt = 0; r.status === 429 && attempt < 20; attempt++) {
      await new Promise((resolve) => setTimeout(resolve, 1000));
      r = await post("/api/enrol", { params });
    }
    if (r.status !== 200) {
      const refused = new Error(refusal(r.json));
      refused.words = true;
      throw refused;
    }
    localStorage.setItem(key, r.json.token);
    history.replaceState(null, "", "/s/" + r.json.token);
    return r.json.token;
  }

  function canvasSize() {
    return { w: canvas.width, h: canvas.height };
  }

  function clientInfo() {
    return {
      user_agent: navigator.userAgent.slice(0, 500),
      screen_width_css: screen.width,
      screen_height_css: screen.height,
      device_pixel_ratio: window.devicePixelRatio || 1,
      canvas_width_px: canvas.width,
      canvas_height_px: canvas.height,
      refresh_hz: state.refreshHz,
      fullscreen: !!document.fullscreenElement,
    };
  }

  async function openRun() {
    for (let attempt = 0; ; attempt++) {
      let r;
      try {
        const body = { token: state.token, tab: state.tab, client: clientInfo() };
        r = await post("/api/open", body);
      } catch (e) {
        notice(T.connection_retrying);
        await new Promise((resolve) => setTimeout(resolve, Math.min(250 * 2 ** attempt, 3000)));
        continue;
      }
      notice("");
      if (r.status === 200) return r.json;
      if (r.json.error === "other_tab") {
        stop(refusal(r.json), "refused");
        return null;
      }
      if (r.json.error === "too_small") {
        // Screened out: their own link when the study names one, never the
        // completion link.
        stop(fill(T.screened_out, r.json.too_small || {}), "screened-out");
        if (r.json.link) {
          showLink(r.json.link, T.button_link);
          setTimeout(() => location.assign(r.json.link), 3000);
        }
        return null;
      }
      if (r.json.error === "rate" || r.status >= 500) {
        await new Promise((resolve) => setTimeout(resolve, 1000));
        continue;
      }
      stop(refusal(r.json), "error");
      return null;
    }
  }

  // The participant fields (the server's form screen, after consent): the
  // values typed are sent as one event; the server validates them and
  // answers with the next screen, or with this form again saying what was
  // wrong.
  function renderForm(view) {
    textEl.replaceChildren();
    const h = document.createElement("h1");
    h.textContent = view.title;
    textEl.appendChild(h);
    if (view.message) {
      const m = document.createElement("p");
      m.className = "notice";
      m.id = "fields-error";
      m.textContent = view.message;
      textEl.appendChild(m);
    }
    const inputs = {};
    for (const f of view.fields || []) {
      const row = document.createElement("p");
      const label = document.createElement("label");
      label.textContent = (f.description || f.name) + (f.required ? "" : " " + view.optional) + " ";
      let input;
      if (f.kind === "choice") {
        input = document.createElement("select");
        const none = document.createElement("option");
        none.value = "";
        none.textContent = "—";
        input.appendChild(none);
        for (const level of f.levels || []) {
          const o = document.createElement("option");
          o.value = level;
          o.textContent = level;
          input.appendChild(o);
        }
      } else {
        input = document.createElement("input");
        input.type = f.kind === "text" ? "text" : "number";
        if (f.kind === "integer") input.step = "1";
        if (f.kind === "number") input.step = "any";
        if (f.min !== undefined && f.min !== null) input.min = String(f.min);
        if (f.max !== undefined && f.max !== null) input.max = String(f.max);
        if (f.kind === "text") input.maxLength = 200;
      }
      input.name = f.name;
      input.id = "field-" + f.name;
      const kept = state.typed && state.typed[f.name];
      if (kept) input.value = kept;
      inputs[f.name] = input;
      label.appendChild(input);
      row.appendChild(label);
      textEl.appendChild(row);
    }
    const go = document.createElement("button");
    go.type = "button";
    go.id = "fields-submit";
    go.textContent = view.submit;
    go.addEventListener("click", (e) => {
      const values = {};
      for (const [name, input] of Object.entries(inputs)) values[name] = input.value;
      // Kept in memory only, to fill the form again when a value is refused.
      state.typed = values;
      if (!state.run || state.finished) return;
      push({ k: "p", t: e.timeStamp, values });
      flush();
    }, { once: true });
    textEl.appendChild(go);
  }

  // The link to the study's outcome address, labelled in the study's words.
  function showLink(url, label) {
    const a = document.createElement("a");
    a.href = url;
    a.textContent = label || T.button_link;
    a.rel = "noreferrer";
    textEl.appendChild(a);
  }

  function begin(open) {
    state.run = open.run;
    state.config = open.config;
    state.first = open.next_seq;
    state.nextSeq = open.next_seq;
    state.events = [];
    state.outcomeUrl = open.outcome_url;
    state.finished = open.finished;
    state.endSeq = null;
    adopt(open.screen, open.next_seq);
    savePending();
  }

  // --- images -------------------------------------------------------------

  async function loadImage(file) {
    // A name starting with "/" is a route of the server (the experiment's own
    // preview image); any other is a file of the stimulus set.
    const url = file.startsWith("/") ? file : "/stimuli/" + encodeURIComponent(file);
    const response = await fetch(url, { credentials: "omit" });
    if (!response.ok) throw new Error("image " + file + ": HTTP " + response.status);
    const blob = await response.blob();
    // Decoded now, with no colour conversion: the grey levels drawn are the file's.
    return createImageBitmap(blob, { colorSpaceConversion: "none", premultiplyAlpha: "none" });
  }

  async function preload(files) {
    const progress = document.getElementById("progress");
    const todo = files.filter((f) => !state.images.has(f));
    progress.max = Math.max(todo.length, 1);
    progress.value = 0;
    setState("loading");
    show("loading");
    let next = 0;
    async function worker() {
      while (next < todo.length) {
        const file = todo[next++];
        for (let attempt = 0; ; attempt++) {
          try {
            state.images.set(file, await loadImage(file));
            break;
          } catch (e) {
            if (attempt >= 5) throw e;
            await new Promise((resolve) => setTimeout(resolve, 500 * (attempt + 1)));
          }
        }
        progress.value += 1;
      }
    }
    await Promise.all([worker(), worker(), worker(), worker()]);
  }

  // --- the refresh rate -----------------------------------------------------

  function measureRefresh(frames) {
    return new Promise((resolve) => {
      const times = [];
      function tick(t) {
        times.push(t);
        if (times.length > frames) {
          const d = [];
          for (let i = 1; i < times.length; i++) d.push(times[i] - times[i - 1]);
          d.sort((a, b) => a - b);
          const median = d[Math.floor(d.length / 2)];
          resolve(median > 0 ? Math.min(Math.max(1000 / median, 10), 1000) : 60);
        } else {
          requestAnimationFrame(tick);
        }
      }
      requestAnimationFrame(tick);
    });
  }

  // --- screens ------------------------------------------------------------

  function renderText(view) {
    textEl.replaceChildren();
    if (view.title) {
      const h = document.createElement("h1");
      h.textContent = view.title;
      textEl.appendChild(h);
    }
    if (view.image) {
      const bitmap = state.images.get(view.image);
      if (bitmap) {
        const c = document.createElement("canvas");
        c.width = bitmap.width;
        c.height = bitmap.height;
        const cx = c.getContext("2d");
        cx.imageSmoothingEnabled = false;
        cx.drawImage(bitmap, 0, 0);
        textEl.appendChild(c);
      }
    }
    if (view.blocks && view.blocks.length > 0) {
      renderBlocks(view.blocks);
    } else {
      for (const p of view.paragraphs || []) {
        const el = document.createElement("p");
        el.textContent = p;
        textEl.appendChild(el);
      }
    }
    if (view.buttons && view.buttons.length > 0) {
      const row = document.createElement("p");
      row.className = "buttons";
      for (const b of view.buttons) {
        const el = document.createElement("button");
        el.type = "button";
        el.textContent = b.label;
        el.dataset.key = b.key;
        el.addEventListener("click", (e) => sendKey(b.key, e.timeStamp));
        row.appendChild(el);
      }
      textEl.appendChild(row);
    }
    if (view.link) showLink(view.link, view.link_label);
  }

  // Markdown blocks (the consent text, parsed by the server): a heading,
  // paragraph or list item each, built from text nodes only, so no text
  // of the study's is ever read as HTML.
  function renderBlocks(blocks) {
    let list = null;
    for (const b of blocks) {
      let el;
      if (b.kind === "item") {
        const ordered = b.marker !== "\u2022";
        if (!list || (list.tagName === "OL") !== ordered) {
          list = document.createElement(ordered ? "ol" : "ul");
          if (ordered) list.start = parseInt(b.marker, 10) || 1;
          textEl.appendChild(list);
        }
        el = document.createElement("li");
        list.appendChild(el);
      } else {
        list = null;
        el = document.createElement(b.kind === "heading" ? "h" + Math.min(Math.max(b.level + 1, 2), 6) : "p");
        textEl.appendChild(el);
      }
      for (const span of b.spans || []) {
        let node = document.createTextNode(span.text);
        if (span.emphasis) {
          const em = document.createElement("em");
          em.appendChild(node);
          node = em;
        }
        if (span.strong) {
          const strong = document.createElement("strong");
          strong.appendChild(node);
          node = strong;
        }
        el.appendChild(node);
      }
    }
  }

  function grey(v) {
    return "rgb(" + v + "," + v + "," + v + ")";
  }

  // Draws the screen; text pages are HTML over the grey canvas.
  function draw(message) {
    const view = message.view;
    const c = state.config;
    ctx.imageSmoothingEnabled = false;
    ctx.fillStyle = grey(c ? c.background_grey : 128);
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    if (view.kind === "calibration") {
      ctx.fillStyle = grey(c.ink_grey);
      ctx.beginPath();
      ctx.arc(canvas.width / 2, canvas.height / 2, c.dot_radius_px, 0, 2 * Math.PI);
      ctx.fill();
    } else if (view.kind === "stimulus") {
      const r = c.stimulus_rect;
      const bitmap = state.images.get(view.image);
      if (bitmap) ctx.drawImage(bitmap, r.x_px, r.y_px, r.width_px, r.height_px);
    }
    if (state.drawnKey !== message.n + ":" + message.id) {
      if (view.kind === "form") {
        renderForm(view);
        show("text");
        canvas.style.cursor = "default";
      } else if (view.kind === "text" || view.kind === "image" || view.kind === "end") {
        const v = Object.assign({}, view);
        if (view.kind === "end" && state.outcomeUrl) v.link = state.outcomeUrl;
        renderText(v);
        show("text");
        canvas.style.cursor = "default";
      } else {
        show(null);
        canvas.style.cursor = "crosshair";
      }
      state.drawnKey = message.n + ":" + message.id;
      document.body.dataset.screen = message.id;
    }
  }

  // Switches to a screen from the next frame on; `cause` is the number of
  // events the client had made when it switched.
  function adopt(message, cause) {
    state.screen = message;
    state.screenCause = cause;
    state.framesOfScreen = 0;
  }

  // The server's screen after it applied every event below `acked`.
  function reconcile(server, acked) {
    const mine = state.screen;
    if (server.n > mine.n) {
      adopt(server, acked);
    } else if (server.n === mine.n && server.id !== mine.id) {
      state.mismatchResets += 1;
      adopt(server, acked);
    } else if (server.n < mine.n && state.screenCause <= acked) {
      // The server applied the click the client anticipated from and did not
      // follow it: the server is right.
      state.mismatchResets += 1;
      adopt(server, acked);
    }
  }

  function push(event) {
    state.events.push(event);
    state.nextSeq += 1;
  }

  function frame(t) {
    if (state.stopped) return;
    requestAnimationFrame(frame);
    if (!state.run || !state.screen) return;
    draw(state.screen);
    state.framesOfScreen += 1;
    // Once the end is acknowledged nothing more is recorded.
    if (state.finished) return;
    // The end screen's first frame is its onset; the session ends on this
    // page once the server has that frame. Later frames of the end screen
    // are not recorded: on a slow connection they would arrive faster than
    // they are acknowledged, and the page would never see an empty queue.
    const endOnset = state.screen.view.kind === "end" && state.endSeq === null;
    if (endOnset) state.endSeq = state.nextSeq;
    if (state.screen.view.kind !== "end" || endOnset) {
      push({ k: "f", t, n: state.screen.n, s: state.screen.id });
    }
    if (performance.now() - state.lastFlush >= FLUSH_MS) flush();
  }

  function devicePoint(e) {
    const sx = canvas.width / canvas.clientWidth;
    const sy = canvas.height / canvas.clientHeight;
    return { x: e.clientX * sx, y: e.clientY * sy };
  }

  function onPointerDown(e) {
    if (!state.run || !state.screen || state.finished || e.button !== 0) return;
    const p = devicePoint(e);
    const event = { k: "d", t: e.timeStamp, x: p.x, y: p.y };
    if (state.screen.input.click === "continue" && outsideFullscreen()) {
      goOnInFullscreen(event);
      return;
    }
    push(event);
    const view = state.screen.view;
    if (view.kind === "calibration" && state.screen.on_accept && state.framesOfScreen > 0) {
      const c = state.config;
      const dx = p.x - canvas.width / 2;
      const dy = p.y - canvas.height / 2;
      if (Math.hypot(dx, dy) <= c.click_tolerance_px) {
        adopt(state.screen.on_accept, state.nextSeq);
      }
    }
    flush();
  }

  // Whether the page ran in fullscreen and has left it (leaving it paused
  // the session): an input that goes on enters it again first.
  function outsideFullscreen() {
    return state.wasFullscreen && !document.fullscreenElement && !!document.documentElement.requestFullscreen;
  }

  async function goOnInFullscreen(event) {
    try {
      await document.documentElement.requestFullscreen();
      state.wasFullscreen = true;
      await waitFrames(3);
    } catch (e) {
      // Fullscreen refused: go on in the window.
    }
    const size = canvasSize();
    if (size.w !== state.runSize.w || size.h !== state.runSize.h) {
      // The window changed size: the session goes on in a new run with the
      // new geometry, as after a reload.
      await flushAll();
      await reopen();
      return;
    }
    push(event);
    flush();
  }

  // The keys as the lab window reads them (key_of in src/present/window.rs):
  // space and Enter go on, Escape pauses, Q quits from the pause, A and D
  // agree and decline on the consent page, the arrows and Page Up/Down
  // scroll it. What each does on a screen is the screen's `input`.
  function keyName(e) {
    if (e.key === " " || e.key === "Enter") return "continue";
    if (e.key === "Escape") return "escape";
    if (e.key === "q" || e.key === "Q") return "quit";
    if (e.key === "a" || e.key === "A") return "agree";
    if (e.key === "d" || e.key === "D") return "decline";
    if (e.key === "ArrowUp" || e.key === "PageUp") return "scroll_up";
    if (e.key === "ArrowDown" || e.key === "PageDown") return "scroll_down";
    return "other";
  }

  // A key, pressed or sent by a page's button (consent: agree, decline,
  // scroll; the pause: go on, stop).
  function sendKey(name, t) {
    if (!state.run || !state.screen || state.finished) return;
    const event = { k: "k", t, key: name };
    if (name === "continue" && state.screen.input.keys.includes("continue") && outsideFullscreen()) {
      goOnInFullscreen(event);
      return;
    }
    push(event);
    flush();
  }

  function onKeyDown(e) {
    if (!state.run || !state.screen || state.finished || e.repeat) return;
    // The form takes its own keys (typing a or d is no answer to consent).
    if (state.screen.view.kind === "form") return;
    const name = keyName(e);
    if (name !== "other") e.preventDefault();
    sendKey(name, e.timeStamp);
  }

  function onPointerMove(e) {
    if (!state.run || !state.screen) return;
    const kind = state.screen.view.kind;
    if (kind !== "calibration" && kind !== "stimulus") return;
    const p = devicePoint(e);
    push({ k: "m", t: e.timeStamp, x: p.x, y: p.y });
  }

  function onFullscreenChange(e) {
    if (document.fullscreenElement) {
      state.wasFullscreen = true;
      return;
    }
    if (state.wasFullscreen && state.run && !state.finished) {
      // Leaving fullscreen pauses the session, as Escape does in the lab.
      push({ k: "k", t: e.timeStamp, key: "escape" });
      flush();
    }
  }

  // --- sending ----------------------------------------------------------------

  async function flush() {
    if (state.inFlight || state.stopped || !state.run) return;
    state.lastFlush = performance.now();
    if (state.events.length === 0) return;
    state.inFlight = true;
    savePending();
    const run = state.run;
    const batch = state.events.slice(0, MAX_BATCH);
    let r = null;
    try {
      r = await post("/api/events", { token: state.token, tab: state.tab, run, first: state.first, events: batch });
    } catch (e) {
      r = null;
    }
    state.inFlight = false;
    if (run !== state.run) return;
    if (r === null || r.status === 429 || r.status >= 500) {
      notice(r === null ? T.connection_lost : "");
      setTimeout(flush, state.retryMs);
      state.retryMs = Math.min(state.retryMs * 2, 3000);
      return;
    }
    state.retryMs = 250;
    notice("");
    if (r.status === 200) {
      const done = r.json.acked - state.first;
      if (done > 0) {
        state.events = state.events.slice(done);
        state.first = r.json.acked;
      }
      savePending();
      reconcile(r.json.screen, r.json.acked);
      const endAcked = state.endSeq !== null && r.json.acked > state.endSeq;
      if (r.json.finished) state.outcomeUrl = r.json.outcome_url;
      if (r.json.finished && !state.finished && state.events.length === 0 && endAcked) finish(r.json);
      if (state.events.length > MAX_BATCH) flush();
      return;
    }
    const error = r.json.error;
    if (error === "run_gone" || error === "gap") {
      // The server restarted (or this run was replaced): the session goes on
      // in a new run at its first unfinished trial.
      await reopen();
    } else if (error === "other_tab") {
      stop(refusal(r.json), "refused");
    } else {
      stop(refusal(r.json), "error");
    }
  }

  async function flushAll() {
    for (let i = 0; i < 50 && state.events.length > 0 && !state.stopped; i++) {
      while (state.inFlight) await new Promise((resolve) => setTimeout(resolve, 20));
      await flush();
    }
  }

  async function reopen() {
    state.run = null;
    state.events = [];
    savePending();
    const open = await openRun();
    if (!open) return;
    state.runSize = canvasSize();
    begin(open);
    if (open.finished) finish(open);
  }

  function finish(answer) {
    state.finished = true;
    setState("ended");
    if (document.fullscreenElement && document.exitFullscreen) {
      document.exitFullscreen().catch(() => {});
    }
    const url = answer.outcome_url;
    if (url) setTimeout(() => location.assign(url), 3000);
  }

  function waitFrames(n) {
    return new Promise((resolve) => {
      function tick() {
        if (--n <= 0) resolve();
        else requestAnimationFrame(tick);
      }
      requestAnimationFrame(tick);
    });
  }

  // --- canvas size in device pixels ---------------------------------------------

  function fitCanvas(width, height) {
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
      state.drawnKey = null;
      if (state.run && state.runSize && !state.finished && state.screen && !document.hidden && width > 0 && height > 0) {
        const kind = state.screen.view.kind;
        // Leaving fullscreen resizes the canvas too, and pauses by itself
        // (onFullscreenChange): one Escape, as in the lab.
        if ((width !== state.runSize.w || height !== state.runSize.h) && (kind === "calibration" || kind === "stimulus") && !outsideFullscreen()) {
          // The trial's geometry no longer holds: pause it.
          push({ k: "k", t: performance.now(), key: "escape" });
          flush();
        }
      }
    }
  }

  function watchSize() {
    const fallback = () =>
      fitCanvas(
        Math.round(canvas.clientWidth * (window.devicePixelRatio || 1)),
        Math.round(canvas.clientHeight * (window.devicePixelRatio || 1)),
      );
    try {
      const ro = new ResizeObserver((entries) => {
        const e = entries[0];
        if (e.devicePixelContentBoxSize) {
          fitCanvas(e.devicePixelContentBoxSize[0].inlineSize, e.devicePixelContentBoxSize[0].blockSize);
        } else {
          fallback();
        }
      });
      ro.observe(canvas, { box: "device-pixel-content-box" });
    } catch (e) {
      window.addEventListener("resize", fallback);
    }
    fallback();
  }

  // --- start ------------------------------------------------------------------

  async function start() {
    document.getElementById("start-button").disabled = true;
    if (document.documentElement.requestFullscreen) {
      try {
        await document.documentElement.requestFullscreen();
        state.wasFullscreen = true;
      } catch (e) {
        state.wasFullscreen = false;
      }
    }
    await waitFrames(3);
    state.refreshHz = await measureRefresh(30);
    const open = await openRun();
    if (!open) return;
    state.runSize = canvasSize();
    try {
      await preload(open.images || []);
    } catch (e) {
      stop(fill(T.images_failed, { reason: e.message }), "error");
      return;
    }
    begin(open);
    setState("running");
    if (open.finished) finish(open);
    requestAnimationFrame(frame);
  }

  async function main() {
    watchSize();
    window.addEventListener("pointerdown", onPointerDown, true);
    window.addEventListener("pointermove", onPointerMove, true);
    window.addEventListener("keydown", onKeyDown, true);
    document.addEventListener("fullscreenchange", onFullscreenChange);
    window.addEventListener("pagehide", savePending);
    document.addEventListener("contextmenu", (e) => e.preventDefault());
    try {
      state.token = await findToken();
    } catch (e) {
      // A refusal in the study's words; anything else (no connection,
      // storage refused) is an error.
      stop(e.words ? e.message : T.error, "error");
      return;
    }
    if (!state.token) {
      stop(T.no_link, "error");
      return;
    }
    state.tab = sessionStorage.getItem("texsearch-tab") || randomId();
    sessionStorage.setItem("texsearch-tab", state.tab);
    await sendLeftovers();
    setState("start");
    show("start");
    document.getElementById("start-button").addEventListener("click", start, { once: true });
  }

  main();
})();
