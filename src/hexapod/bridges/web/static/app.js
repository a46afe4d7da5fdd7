// The phone page: two nipplejs sticks (walk, spin), buttons, and the 10 Hz status, over one WebSocket.
// The protocol is described in hexapod/bridges/web/protocol.py. Sticks are sent raw (−1…1); the robot applies
// its own [gamepad] deadzone and mapping, so the page drives as the pad does.
"use strict";
(function () {
  const SEND_MS = 50;            // 20 Hz while a stick is touched; the robot stops 0.5 s after the last one
  const RECONNECT_MS = 1000;
  const $ = (id) => document.getElementById(id);

  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  if (token) {
    // The server set a cookie with it: keep the token out of the address bar (and out of screenshots).
    history.replaceState(null, "", location.pathname);
  }

  let ws = null;
  let hello = null;
  let status = null;
  let timer = null;
  const sticks = { speed: 0, turn: 0, spin: 0 };
  const touched = { walk: false, spin: false, keys: false };
  const pose = {};
  let poseTimer = null;

  // -- connection ------------------------------------------------------------------------------------

  function connect() {
    const scheme = location.protocol === "https:" ? "wss://" : "ws://";
    ws = new WebSocket(scheme + location.host + "/ws" + (token ? "?token=" + encodeURIComponent(token) : ""));
    ws.onopen = () => setPill($("link"), "connected", "ok");
    ws.onmessage = (event) => {
      let message;
      try { message = JSON.parse(event.data); } catch (e) { return; }
      if (message.type === "hello") onHello(message);
      else if (message.type === "status") onStatus(message);
      else if (message.type === "refused") toast("Not sent: " + message.why);
      else if (message.type === "dropped") toast("The robot dropped a message: " + message.why);
    };
    ws.onclose = () => {
      ws = null;
      stopSending();
      setPill($("link"), "disconnected", "bad");
      showState("no link", "nodata");
      setTimeout(connect, RECONNECT_MS);
    };
  }

  function send(message) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(message));
  }

  // -- driving ---------------------------------------------------------------------------------------

  function sendSticks() {
    send({ type: "sticks", speed: round(sticks.speed), turn: round(sticks.turn), spin: round(sticks.spin) });
  }

  // A body pose off level is sent on too: a page that falls silent hands the robot back to the local input's
  // (level) pose after 0.5 s, so holding a pose means holding the line.
  function poseHeld() { return Object.values(pose).some((v) => v !== 0); }
  function touching() { return touched.walk || touched.spin || touched.keys || poseHeld(); }

  function updateSending() {
    if (touching()) {
      if (timer === null) { sendSticks(); timer = setInterval(sendSticks, SEND_MS); }
    } else if (timer !== null) {
      stopSending();
      sendSticks();  // the release: zeros, the robot stops now rather than after the timeout
    }
  }

  function stopSending() {
    if (timer !== null) { clearInterval(timer); timer = null; }
  }

  function stick(zone, options, onMove, onEnd) {
    const manager = nipplejs.create(Object.assign({
      zone: zone, mode: "static", position: { left: "50%", top: "50%" }, restOpacity: 0.9, fadeTime: 0,
    }, options));
    manager.on("start", () => { zone.classList.add("active"); onMove(0, 0); });
    manager.on("move", (event) => onMove(event.data.vector.x, event.data.vector.y));
    manager.on("end", () => { zone.classList.remove("active"); onEnd(); });
    return manager;
  }

  stick($("joystick"), {
    size: 140, color: { front: "radial-gradient(circle at 40% 35%, #7fd0ff, #2b8fd6)", back: "rgba(63,182,255,.10)" },
  }, (x, y) => {
    sticks.speed = y; sticks.turn = x; touched.walk = true; updateSending();
  }, () => {
    sticks.speed = 0; sticks.turn = 0; touched.walk = false; updateSending();
  });

  stick($("spin"), {
    size: 110, lockX: true,
    color: { front: "radial-gradient(circle at 40% 35%, #ffd37a, #e0981b)", back: "rgba(0,0,0,0)" },
  }, (x) => {
    sticks.spin = x; touched.spin = true; updateSending();
  }, () => {
    sticks.spin = 0; touched.spin = false; updateSending();
  });

  // Desktop: arrows or WASD walk, Q/E spin, space is STOP.
  const keys = new Set();
  function fromKeys() {
    const has = (...names) => names.some((k) => keys.has(k));
    sticks.speed = (has("ArrowUp", "w") ? 1 : 0) - (has("ArrowDown", "s") ? 1 : 0);
    sticks.turn = (has("ArrowRight", "d") ? 0.6 : 0) - (has("ArrowLeft", "a") ? 0.6 : 0);
    sticks.spin = (has("e") ? 0.6 : 0) - (has("q") ? 0.6 : 0);
    touched.keys = keys.size > 0;
    updateSending();
  }
  const DRIVE_KEYS = ["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "w", "a", "s", "d", "q", "e"];
  document.addEventListener("keydown", (event) => {
    if (event.target instanceof HTMLInputElement) return;
    const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
    if (key === " ") { event.preventDefault(); pressStop(); return; }
    if (DRIVE_KEYS.includes(key)) { event.preventDefault(); keys.add(key); fromKeys(); }
  });
  document.addEventListener("keyup", (event) => {
    const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
    if (keys.delete(key)) fromKeys();
  });
  window.addEventListener("blur", () => { keys.clear(); fromKeys(); });

  // -- buttons ---------------------------------------------------------------------------------------

  function pressStop() {
    send({ type: "stop" });
    const button = $("stop");
    button.classList.add("pressed");
    setTimeout(() => button.classList.remove("pressed"), 150);
    if (navigator.vibrate) navigator.vibrate(80);
  }
  // pointerdown, not click: a STOP acts the moment it is touched.
  $("stop").addEventListener("pointerdown", (event) => { event.preventDefault(); pressStop(); });
  $("stand").addEventListener("click", () => send({ type: "stand" }));
  $("sit").addEventListener("click", () => send({ type: "sit" }));
  $("take").addEventListener("click", () => send({ type: "take" }));

  function onHello(message) {
    hello = message;
    buildGaits(message.gaits || []);
    if (!document.querySelector("#pose-sliders input")) buildPose(message.pose_limits);
    else if (poseHeld()) { sendPose(); updateSending(); }  // reconnected with the body still posed
  }

  function buildGaits(gaits) {
    const box = $("gait-buttons");
    box.textContent = "";
    $("gaits").hidden = gaits.length === 0;
    for (const name of gaits) {
      const button = document.createElement("button");
      button.type = "button";
      button.textContent = name;
      button.dataset.gait = name;
      button.setAttribute("role", "radio");
      button.addEventListener("click", () => send({ type: "gait", name: name }));
      box.appendChild(button);
    }
  }

  const POSE_UNITS = { x: "mm", y: "mm", z: "mm", roll: "°", pitch: "°", yaw: "°" };
  const POSE_NAMES = { x: "shift →", y: "shift ↑", z: "height", roll: "roll", pitch: "pitch", yaw: "yaw" };

  function buildPose(limits) {
    const box = $("pose-sliders");
    box.textContent = "";
    $("pose").hidden = !limits;
    if (!limits) return;
    for (const key of Object.keys(POSE_UNITS)) {
      if (!(key in limits)) continue;
      const angle = POSE_UNITS[key] === "°";
      const max = angle ? limits[key] * 180 / Math.PI : limits[key];
      const row = document.createElement("label");
      row.className = "slider";
      const name = document.createElement("span");
      name.textContent = POSE_NAMES[key];
      const input = document.createElement("input");
      Object.assign(input, { type: "range", min: -max, max: max, step: angle ? 0.5 : 1, value: 0 });
      input.dataset.pose = key;
      input.setAttribute("data-testid", "pose-" + key);
      const shown = document.createElement("span");
      const show = () => { shown.textContent = signed(Number(input.value), angle ? 1 : 0) + (angle ? "°" : " mm"); };
      input.addEventListener("input", () => {
        pose[key] = angle ? Number(input.value) * Math.PI / 180 : Number(input.value);
        show();
        schedulePose();
        updateSending();
      });
      show();
      pose[key] = 0;
      row.append(name, input, shown);
      box.appendChild(row);
    }
  }

  function sendPose() { send(Object.assign({ type: "pose" }, roundAll(pose))); }

  function schedulePose() {
    if (poseTimer !== null) return;  // at most 20 messages a second while a slider moves
    poseTimer = setTimeout(() => { poseTimer = null; sendPose(); }, SEND_MS);
  }

  $("pose-reset").addEventListener("click", () => {
    for (const input of document.querySelectorAll("#pose-sliders input")) {
      input.value = 0;
      input.dispatchEvent(new Event("input"));
    }
  });

  // -- status ----------------------------------------------------------------------------------------

  function onStatus(s) {
    status = s;
    const control = { you: ["you drive", "ok"], other: ["watching", "warn"], free: ["nobody drives", ""] }[s.control];
    setPill($("control"), control[0], control[1]);
    document.body.classList.toggle("watching", s.control === "other");
    const banner = $("banner");
    const local = s.driver === "local" && s.command && s.command !== "stop";
    if (s.control === "other") {
      banner.hidden = false;
      $("banner-text").textContent = "Another page drives the robot.";
      $("take").hidden = false;
    } else if (local) {
      banner.hidden = false;
      $("banner-text").textContent = "The gamepad drives: it has precedence.";
      $("take").hidden = true;
    } else if (s.latched) {
      banner.hidden = false;
      $("banner-text").textContent = "Stopped. Let go of the stick to drive again.";
      $("take").hidden = true;
    } else {
      banner.hidden = true;
    }

    if (s.stale || s.state === "no data") {
      showState(s.state === "no data" ? "no data" : "loop stalled", "nodata");
    } else {
      showState(s.state, s.state);
    }
    $("command").textContent = s.command ? "asked " + s.command : "";
    $("speed").textContent = s.speed === undefined ? "—" : signed(s.speed, 0) + " mm/s";
    $("turn").textContent = turnText(s);
    $("turn-note").textContent = s.yaw_rate ? signed(s.yaw_rate, 2) + " rad/s" + (s.yaw_rate > 0 ? " left" : " right") : "";
    $("gait-value").textContent = s.gait == null ? "—" : String(s.gait);
    $("pose-value").textContent = poseText(s.pose);
    const battery = batteryText(s.battery);
    setValue($("battery"), battery);
    $("battery-note").textContent = battery[2];
    const tilt = tiltText(s.tilt);
    $("tilt").textContent = tilt[0];
    $("tilt-note").textContent = tilt[1];
    const loop = $("loop");
    if (s.stale) setValue(loop, ["stalled", "bad"]);
    else setValue(loop, [s.tick_hz ? s.tick_hz.toFixed(0) + " Hz" : "…", s.tick_hz && s.tick_hz < 45 ? "warn" : ""]);
    const loopNote = $("loop-note");
    loopNote.textContent = s.overruns ? s.overruns + " overruns" :
      s.period_error_ms == null ? "" : s.period_error_ms.toFixed(1) + " ms late";
    loopNote.title = "start of the last tick after its deadline; overruns: ticks that ended after the next deadline";
    const odo = $("odometry");
    odo.textContent = s.odometry ? signed(s.odometry.x / 1000, 2) + " m" : "—";
    $("odometry-note").textContent = s.odometry ?
      "left " + signed(s.odometry.y / 1000, 2) + " · " + signed(s.odometry.heading * 180 / Math.PI, 0) + "°" : "";
    if (s.odometry) { odo.dataset.forward = s.odometry.x; odo.dataset.left = s.odometry.y; }
    for (const button of document.querySelectorAll("#gait-buttons button")) {
      const on = button.dataset.gait === s.gait;
      button.classList.toggle("on", on);
      button.setAttribute("aria-checked", on ? "true" : "false");
    }
  }

  function showState(text, kind) {
    const el = $("state");
    el.textContent = text;
    el.className = "state " + String(kind).replace(/[^a-z-]/g, "");
  }

  function turnText(s) {
    if (s.yaw_rate === undefined) return "—";
    if (s.yaw_rate === 0) return s.speed ? "straight" : "—";
    if (s.radius === null) return "spin " + signed(s.yaw_rate, 2) + " rad/s";
    return "R " + signed(s.radius, 0) + " mm";
  }

  function poseText(p) {
    if (!p || typeof p !== "object") return p == null ? "—" : String(p);
    const parts = [];
    for (const key of ["x", "y", "z"]) if (p[key]) parts.push(key + " " + signed(p[key], 0));
    for (const key of ["roll", "pitch", "yaw"]) if (p[key]) parts.push(key[0] + " " + signed(p[key] * 180 / Math.PI, 0) + "°");
    return parts.length ? parts.join(" ") : "level";
  }

  function batteryText(b) {
    // BatteryStatus: volts, average (V), cells, amps (A or null), level ok|warn|critical, fault.
    if (b == null) return ["—", "", ""];
    const volts = b.average ?? b.volts;
    const text = volts == null ? "no reading" : volts.toFixed(2) + " V";
    let note = (volts != null && b.cells ? (volts / b.cells).toFixed(2) + " V/cell" : "") +
      (b.amps != null ? " · " + b.amps.toFixed(1) + " A" : "");
    if (b.fault) note = "sensor fault";
    const level = b.level === "critical" ? "bad" : b.level === "warn" || b.fault ? "warn" : "";
    return [text, level, note];
  }

  function tiltText(t) {
    // Tilt: roll, pitch rad (+ roll = right side down, + pitch = nose up); the larger one, then which.
    if (t == null || typeof t !== "object") return ["—", ""];
    const deg = (v) => signed(v * 180 / Math.PI, 1) + "°";
    const roll = t.roll ?? 0, pitch = t.pitch ?? 0;
    return Math.abs(pitch) >= Math.abs(roll) ? [deg(pitch), "pitch · roll " + deg(roll)]
      : [deg(roll), "roll · pitch " + deg(pitch)];
  }


  // -- little helpers --------------------------------------------------------------------------------

  function round(v) { return Math.round(v * 1000) / 1000; }
  function roundAll(o) { const out = {}; for (const k in o) out[k] = round(o[k]); return out; }
  function signed(v, digits) { const t = Number(v).toFixed(digits); return (Number(t) > 0 ? "+" : Number(t) < 0 ? "−" : "") + t.replace("-", ""); }
  function setPill(el, text, kind) { el.textContent = text; el.className = "pill " + (kind || ""); }
  function setValue(el, pair) { el.textContent = pair[0]; el.className = "value " + pair[1]; }
  let toastTimer = null;
  function toast(text) {
    const el = $("toast");
    el.textContent = text;
    el.classList.add("show");
    clearTimeout(toastTimer);
    toastTimer = setTimeout(() => el.classList.remove("show"), 2500);
  }

  // Keep the phone's screen on while the page is open (where the browser allows it).
  if (navigator.wakeLock) {
    const lock = () => navigator.wakeLock.request("screen").catch(() => {});
    lock();
    document.addEventListener("visibilitychange", () => { if (document.visibilityState === "visible") lock(); });
  }
  // A hidden page (screen off, another app) must not keep driving.
  document.addEventListener("visibilitychange", () => {
    if (document.visibilityState !== "visible") {
      touched.walk = touched.spin = touched.keys = false;
      sticks.speed = sticks.turn = sticks.spin = 0;
      updateSending();
    }
  });

  connect();
})();
