// Waldo assistant page: no framework, no network beyond this page's own WebSocket.
"use strict";
(function () {
  const token = new URLSearchParams(location.search).get("token") || "";
  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const $ = (id) => document.getElementById(id);
  let ws = null;
  window.waldo = { shown: 0, frame: -1, state: null, shownAt: {}, shownState: null };
  const stateOf = new Map();          // frame id -> the state sent with it (the last few)

  function send(action, extra) {
    if (ws && ws.readyState === 1) ws.send(JSON.stringify(Object.assign({ action: action }, extra || {})));
  }

  function text(el, s) { el.textContent = s == null ? "" : String(s); }

  function row(cells) {
    const tr = document.createElement("tr");
    for (const c of cells) {
      const td = document.createElement("td");
      text(td, c[0]);
      if (c[1]) td.className = c[1];
      tr.appendChild(td);
    }
    return tr;
  }

  // register: in the rest-pose stage, once every motor seen is within tolerance (no camera: always), as the
  // picture on the canvas shows it (not a newer state whose picture has not come yet). A motor at the edge of
  // what the tags show flickers out of single tracking results, so the button stays offered REGISTER_HOLD_MS
  // after the last picture that showed all at rest, and a press names that picture.
  const REGISTER_HOLD_MS = 1500;
  let lastAtRest = null;               // { frame, t } of the last picture shown with every motor at rest
  function offerRegister(st) {
    const reg = $("register");
    const now = performance.now();
    if (st.stage === "alignment" && st.all_ok === true && typeof st.frame === "number") lastAtRest = { frame: st.frame, t: now };
    if (st.stage !== "alignment") lastAtRest = null;
    const held = lastAtRest !== null && now - lastAtRest.t < REGISTER_HOLD_MS;
    reg.disabled = st.stage !== "alignment" || (st.all_ok === false && !held);
    reg.classList.toggle("ready", !reg.disabled);
  }

  // What the side panel shows of a state, as the strings it displays: the panel is rebuilt only when they
  // change, at most once an animation frame (a state comes with every picture, up to 60 a second).
  function panelOf(st) {
    const devices = Object.assign({}, st.devices || {});
    if (st.stage === "posing" && "hip" in st) {
      devices.hip = st.hip ? ["hip.x", "hip.y", "hip.z"].map((c) => st.hip[c] == null ? "–" : st.hip[c].toFixed(3)).join(" ") + " m"
                           : "not seen";
    }
    if (st.configuration) devices.configuration = st.configuration;
    return {
      stage: st.stage,
      title: st.title,
      text: (st.message ? st.message + " — " : "") + (st.text || ""),
      alert: (st.faults || []).join(" · "),
      motors: (st.motors || []).map((r) => {
        const cls = r.ok ? "ok" : (Math.abs(r.turn_deg) < 15 ? "warn" : "bad");
        const dir = r.turn_deg > 0 ? "↺" : "↻";
        return [[r.element + " (" + r.port + ")"], [dir + " " + Math.abs(r.turn_deg).toFixed(0) + "°", cls],
                [r.ok ? "at rest" : "turn", cls]];
      }),
      gauges: (st.readings || []).map((r) => {
        const f = r.value == null ? 0.5 : Math.max(0, Math.min(1, (r.value - r.lo) / (r.hi - r.lo)));
        const z = Math.max(0, Math.min(1, (0 - r.lo) / (r.hi - r.lo)));
        return [r.id + ": " + (r.value == null ? "–" : r.value.toFixed(1) + " " + r.unit),
                (100 * Math.min(f, z)).toFixed(1) + "%", (100 * Math.abs(f - z)).toFixed(1) + "%"];
      }),
      devices: Object.entries(devices).map(([k, v]) => [k, v == null ? "" : String(v)]),
    };
  }

  let panelNext = null;                // the newest state, its panel drawn on the next animation frame
  let panelShown = "";                 // what the panel shows now (its strings, as JSON)
  function drawPanel() {
    const p = panelOf(panelNext);
    panelNext = null;
    const key = JSON.stringify(p);
    if (key === panelShown) return;
    panelShown = key;
    for (const b of document.querySelectorAll("#stages button")) b.classList.toggle("on", b.dataset.stage === p.stage);
    text($("title"), p.title);
    text($("text"), p.text);
    text($("alert"), p.alert);
    $("motors").replaceChildren(...p.motors.map(row));
    $("gauges").replaceChildren(...p.gauges.map(([label, left, width]) => {
      const d = document.createElement("div");
      d.className = "gauge";
      const l = document.createElement("div");
      text(l, label);
      const bar = document.createElement("div");
      bar.className = "bar";
      const span = document.createElement("span");
      span.style.left = left;
      span.style.width = width;
      bar.appendChild(span);
      d.appendChild(l);
      d.appendChild(bar);
      return d;
    }));
    const dl = $("devices");
    dl.replaceChildren();
    for (const [k, v] of p.devices) {
      const dt = document.createElement("dt"); text(dt, k);
      const dd = document.createElement("dd"); text(dd, v);
      dl.appendChild(dt); dl.appendChild(dd);
    }
  }

  function render(st) {
    window.waldo.state = st;
    if (typeof st.frame === "number") {
      stateOf.set(st.frame, st);
      if (stateOf.size > 16) stateOf.delete(stateOf.keys().next().value);
    }
    // (a state without a picture is a fault report while no frame comes: it cannot say the prop is at rest)
    if (typeof st.frame !== "number" && st.stage !== "alignment") offerRegister(st);
    if (panelNext === null) requestAnimationFrame(drawPanel);
    panelNext = st;
  }

  async function showFrame(buf) {
    const id = new DataView(buf).getUint32(0, true);
    const bmp = await createImageBitmap(new Blob([new Uint8Array(buf, 4)], { type: "image/jpeg" }));
    if (canvas.width !== bmp.width || canvas.height !== bmp.height) {
      canvas.width = bmp.width; canvas.height = bmp.height;
    }
    ctx.drawImage(bmp, 0, 0);
    bmp.close();
    const t = performance.timeOrigin + performance.now();
    window.waldo.frame = id;
    window.waldo.shownState = stateOf.get(id) || null;     // what the picture on the canvas shows
    if (window.waldo.shownState) offerRegister(window.waldo.shownState);
    window.waldo.shown += 1;
    canvas.dataset.frame = String(id);
    send("shown", { frame: id, t: t / 1000 });
  }

  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    ws = new WebSocket(proto + "//" + location.host + "/ws?token=" + encodeURIComponent(token));
    ws.binaryType = "arraybuffer";
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") {
        let st = null;
        try { st = JSON.parse(ev.data); } catch (e) { return; }
        if (st && typeof st === "object") render(st);
      } else {
        showFrame(ev.data);
      }
    };
    ws.onclose = () => {
      text($("alert"), "the assistant stopped (reconnecting…)");
      setTimeout(connect, 1000);
    };
  }

  document.querySelectorAll("#stages button").forEach((b) => b.addEventListener("click", () => send("stage", { name: b.dataset.stage })));
  $("next").addEventListener("click", () => send("next"));
  $("back").addEventListener("click", () => send("back"));
  // register names the picture it was pressed on: the session takes it if that picture showed all at rest
  const register = () => {
    const held = lastAtRest !== null && performance.now() - lastAtRest.t < REGISTER_HOLD_MS;
    send("register", { frame: held ? lastAtRest.frame : window.waldo.frame });
  };
  $("register").addEventListener("click", register);
  $("keyframe").addEventListener("click", () => send("keyframe"));
  document.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.altKey || e.metaKey) return;
    const k = e.key;
    if (k === "n" || k === "ArrowRight") send("next");
    else if (k === "b" || k === "ArrowLeft") send("back");
    else if (k === "r") register();
    else if (k === "k") send("keyframe");
    else if (k === "c") send("configuration", { name: "+1" });
    else if (k === "1") send("stage", { name: "assembly" });
    else if (k === "2") send("stage", { name: "alignment" });
    else if (k === "3") send("stage", { name: "posing" });
    else return;
    e.preventDefault();
  });
  connect();
})();
