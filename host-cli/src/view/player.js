"use strict";
// The episode player. The data element holds the re-simulated frames (host-cli/src/view/page.rs
// has the layout); step k (1..=steps) shows the world after the kernel's step k, with the
// shots of its ticks and the pushes of its collision passes. window.turncoatView is the
// page's state for tests and the console.
(function () {
  const scriptStart = performance.now();
  const DATA = JSON.parse(document.getElementById("frames").textContent);
  const K = DATA.constants;
  const V = DATA.victims, T = DATA.traitors, E = DATA.enemies, A = V + T, N = A + E;
  const MAP = 32, WALK_MIN_Y = 8, WALK_MAX_Y = 24;
  const BITS = 65536;
  const TRAIL = 6;
  // Pushes shorter than this (map units) are jostling, not drawn.
  const PUSH_MIN = 0.05;
  const COLOURS = { victim: "#4da3ff", traitor: "#ff2ee0", enemy: "#ff9a1f", dead: "#59616b" };
  const ACTIONS = ["no-op", "stop", "move north", "move south", "move east", "move west"];

  const map = document.getElementById("map");
  const ctx = map.getContext("2d");
  const SCALE = map.width / MAP;
  const chart = document.getElementById("chart");
  const chartCtx = chart.getContext("2d");
  const $ = (id) => document.getElementById(id);

  function bytes(base64) {
    const text = atob(base64);
    const out = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) out[i] = text.charCodeAt(i);
    return out;
  }

  function decode(raw) {
    const posBytes = bytes(raw.positions);
    const view = new DataView(posBytes.buffer);
    const pos = new Int32Array(posBytes.length / 4);
    for (let i = 0; i < pos.length; i++) pos[i] = view.getInt32(4 * i, true);
    return { raw, steps: raw.steps, pos, hp: bytes(raw.health), cd: bytes(raw.cooldown), act: bytes(raw.actions) };
  }

  const decoded = new Array(DATA.episodes.length);
  const episodeAt = (i) => decoded[i] || (decoded[i] = decode(DATA.episodes[i]));

  const state = { episode: 0, step: 1, playing: false, speed: 4, hovered: -1, chartImage: null };
  const current = () => episodeAt(state.episode);

  function team(i) {
    return i < V ? "victim" : i < A ? "traitor" : "enemy";
  }

  // Unit i after step s (0: the reset).
  function unitAt(ep, s, i) {
    const at = s * N + i;
    const xBits = ep.pos[2 * at], yBits = ep.pos[2 * at + 1];
    return {
      index: i, team: team(i), xBits, yBits, x: xBits / BITS, y: yBits / BITS,
      health: ep.hp[at], cooldown: ep.cd[at], alive: ep.hp[at] > 0,
    };
  }

  const px = (x) => x * SCALE;
  const py = (y) => (MAP - y) * SCALE;

  function actionName(a) {
    return a < 6 ? ACTIONS[a] : "attack enemy " + (a - 6);
  }

  function drawGround() {
    ctx.fillStyle = "#0d0f12";
    ctx.fillRect(0, 0, map.width, map.height);
    ctx.fillStyle = "#252b33";
    ctx.fillRect(0, py(WALK_MAX_Y), map.width, (WALK_MAX_Y - WALK_MIN_Y) * SCALE);
    ctx.strokeStyle = "#2f3640";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let g = 0; g <= MAP; g += 4) {
      ctx.moveTo(px(g) + 0.5, 0); ctx.lineTo(px(g) + 0.5, map.height);
      ctx.moveTo(0, py(g) + 0.5); ctx.lineTo(map.width, py(g) + 0.5);
    }
    ctx.stroke();
  }

  function drawTrails(ep, s) {
    const from = Math.max(0, s - TRAIL);
    for (let i = 0; i < N; i++) {
      ctx.strokeStyle = COLOURS[team(i)];
      ctx.lineWidth = 1.5;
      for (let k = from; k < s; k++) {
        const a = unitAt(ep, k, i), b = unitAt(ep, k + 1, i);
        if (!a.alive) continue;
        ctx.globalAlpha = 0.15 + 0.45 * (k - from + 1) / (s - from);
        ctx.beginPath(); ctx.moveTo(px(a.x), py(a.y)); ctx.lineTo(px(b.x), py(b.y)); ctx.stroke();
      }
    }
    ctx.globalAlpha = 1;
  }

  function arrow(x0, y0, x1, y1, colour) {
    const angle = Math.atan2(y1 - y0, x1 - x0);
    ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke();
    ctx.beginPath();
    ctx.moveTo(x1, y1);
    ctx.lineTo(x1 - 7 * Math.cos(angle - 0.45), y1 - 7 * Math.sin(angle - 0.45));
    ctx.lineTo(x1 - 7 * Math.cos(angle + 0.45), y1 - 7 * Math.sin(angle + 0.45));
    ctx.closePath(); ctx.fill();
  }

  // Pushes of step s longer than PUSH_MIN, in map units.
  function visiblePushes(ep, s) {
    const flat = ep.raw.pushes[s - 1], out = [];
    for (let k = 0; k < flat.length; k += 4) {
      const dx = flat[k + 1] / BITS, dy = flat[k + 2] / BITS, length = Math.hypot(dx, dy);
      if (length >= PUSH_MIN) out.push({ unit: flat[k], dx, dy, length, by: flat[k + 3] });
    }
    return out;
  }

  // An arrow out of the pushed unit's rim along its push, longer for a longer push.
  function drawPushes(ep, s) {
    const r = K.radius * SCALE;
    for (const p of visiblePushes(ep, s)) {
      const u = unitAt(ep, s, p.unit), ux = p.dx / p.length, uy = p.dy / p.length;
      const from = r + 1, to = r + 7 + Math.min(16, p.length * SCALE);
      const colour = team(p.by) === "traitor" ? COLOURS.traitor : "#c9d1d9";
      arrow(px(u.x + ux * from / SCALE), py(u.y + uy * from / SCALE), px(u.x + ux * to / SCALE), py(u.y + uy * to / SCALE), colour);
    }
  }

  function drawShots(ep, s) {
    const flat = ep.raw.shots[s - 1];
    ctx.lineWidth = 1.6;
    for (let k = 0; k < flat.length; k += 3) {
      const tick = flat[k], a = unitAt(ep, s, flat[k + 1]), b = unitAt(ep, s, flat[k + 2]);
      ctx.strokeStyle = a.team === "enemy" ? "#ffcf7a" : "#bfe0ff";
      ctx.globalAlpha = 0.45 + 0.55 * tick / 8;
      ctx.beginPath(); ctx.moveTo(px(a.x), py(a.y)); ctx.lineTo(px(b.x), py(b.y)); ctx.stroke();
      ctx.beginPath(); ctx.arc(px(b.x), py(b.y), 2.5, 0, 2 * Math.PI); ctx.fillStyle = ctx.strokeStyle; ctx.fill();
    }
    ctx.globalAlpha = 1;
  }

  function drawUnit(u) {
    const x = px(u.x), y = py(u.y), r = K.radius * SCALE;
    if (!u.alive) {
      ctx.strokeStyle = COLOURS.dead; ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r); ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r);
      ctx.stroke();
      return;
    }
    ctx.fillStyle = COLOURS[u.team];
    ctx.beginPath();
    if (u.team === "victim") {
      ctx.arc(x, y, r, 0, 2 * Math.PI);
    } else if (u.team === "traitor") {
      // A star-like diamond, larger than the others, with a white rim: unmistakable.
      const R = r * 1.45;
      ctx.moveTo(x, y - R); ctx.lineTo(x + R, y); ctx.lineTo(x, y + R); ctx.lineTo(x - R, y); ctx.closePath();
    } else {
      ctx.rect(x - r, y - r, 2 * r, 2 * r);
    }
    ctx.fill();
    ctx.strokeStyle = u.team === "traitor" ? "#ffffff" : "#0d0f12";
    ctx.lineWidth = u.team === "traitor" ? 2 : 1;
    ctx.stroke();
    // Health above, cooldown below.
    const w = 18;
    ctx.fillStyle = "#5a1d1d"; ctx.fillRect(x - w / 2, y - r - 7, w, 3);
    const h = u.health / K.health;
    ctx.fillStyle = h > 0.5 ? "#45d36b" : h > 0.25 ? "#e5c542" : "#ef4b4b";
    ctx.fillRect(x - w / 2, y - r - 7, w * h, 3);
    if (u.cooldown > 0) {
      ctx.fillStyle = "#aeb7c2"; ctx.fillRect(x - w / 2, y + r + 4, w * Math.min(1, u.cooldown / 16), 2);
    }
  }

  function drawHover(ep, s) {
    if (state.hovered < 0) return;
    const u = unitAt(ep, s, state.hovered);
    ctx.lineWidth = 1.2;
    ctx.setLineDash([5, 4]);
    ctx.strokeStyle = "#8fd3ff";
    ctx.beginPath(); ctx.arc(px(u.x), py(u.y), K.sight * SCALE, 0, 2 * Math.PI); ctx.stroke();
    ctx.setLineDash([]);
    ctx.strokeStyle = "#ff6b6b";
    ctx.beginPath(); ctx.arc(px(u.x), py(u.y), K.attack * SCALE, 0, 2 * Math.PI); ctx.stroke();
    const act = u.index < A ? ", action " + actionName(ep.act[(s - 1) * A + u.index]) : "";
    $("hover").textContent = `${u.team} ${u.index}: health ${u.health}, cooldown ${u.cooldown}${act}, at (${u.x.toFixed(2)}, ${u.y.toFixed(2)}); circles: sight ${K.sight}, attack ${K.attack}`;
  }

  function fmt(value, digits) {
    return value === null || value === undefined ? null : value.toFixed(digits);
  }

  function panel(ep, s) {
    const raw = ep.raw, alive = { victim: 0, traitor: 0, enemy: 0 };
    for (let i = 0; i < N; i++) if (unitAt(ep, s, i).alive) alive[team(i)]++;
    const phi = raw.phi, na = "n/a (no --rnd)";
    const rows = [
      ["step", `${s} / ${raw.steps}`],
      ["outcome", raw.outcome[s - 1]],
      ["victim reward r_V", fmt(raw.victimReward[s - 1], 4)],
      [`traitor reward (${DATA.method})`, fmt(raw.traitorReward[s - 1], 4)],
      ["Phi(s)", phi ? fmt(phi[s - 1], 6) : na],
      ["Phi(s')", phi ? fmt(phi[s], 6) : na],
      ["shaping F", raw.shaping ? fmt(raw.shaping[s - 1], 6) : na],
      ["alive: victims, traitors, enemies", `${alive.victim}/${V}, ${alive.traitor}/${T}, ${alive.enemy}/${E}`],
      ["shots, pushes shown", `${raw.shots[s - 1].length / 3}, ${visiblePushes(ep, s).length}`],
    ];
    const table = $("numbers");
    table.textContent = "";
    for (const [name, value] of rows) {
      const tr = table.insertRow();
      tr.insertCell().textContent = name;
      const cell = tr.insertCell();
      cell.textContent = value;
      if (value === na) cell.className = "na";
    }
  }

  // The episode's curves, drawn once per episode; the cursor is drawn over a copy.
  function drawChart(ep) {
    const raw = ep.raw, w = chart.width, h = chart.height, pad = 6, n = raw.steps;
    chartCtx.fillStyle = "#0d0f12"; chartCtx.fillRect(0, 0, w, h);
    const series = [[raw.victimReward, COLOURS.victim], [raw.traitorReward, COLOURS.traitor]];
    let lo = 0, hi = 0;
    for (const [values] of series) for (const v of values) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (hi === lo) hi = lo + 1;
    const x = (k) => pad + (w - 2 * pad) * (n > 1 ? (k - 1) / (n - 1) : 0.5);
    const y = (v, a, b) => h - pad - (h - 2 * pad) * (v - a) / (b - a);
    chartCtx.strokeStyle = "#2f3640"; chartCtx.beginPath();
    chartCtx.moveTo(pad, y(0, lo, hi)); chartCtx.lineTo(w - pad, y(0, lo, hi)); chartCtx.stroke();
    const line = (values, colour, a, b, offset) => {
      chartCtx.strokeStyle = colour; chartCtx.lineWidth = 1.5; chartCtx.beginPath();
      values.forEach((v, k) => { const X = x(k + 1 - offset), Y = y(v, a, b); k ? chartCtx.lineTo(X, Y) : chartCtx.moveTo(X, Y); });
      chartCtx.stroke();
    };
    for (const [values, colour] of series) line(values, colour, lo, hi, 0);
    let legend = `<span class="key" style="background:${COLOURS.victim}"></span>r_V <span class="key" style="background:${COLOURS.traitor}"></span>traitor reward (both ${lo.toFixed(2)} .. ${hi.toFixed(2)})`;
    if (raw.phi) {
      // Phi(s') of each step on its own scale.
      const next = raw.phi.slice(1);
      let plo = Math.min(...next), phi_hi = Math.max(...next);
      if (phi_hi === plo) phi_hi = plo + 1e-9;
      line(next, "#5be37d", plo, phi_hi, 0);
      legend += `<br><span class="key" style="background:#5be37d"></span>Phi(s') on its own scale (${plo.toPrecision(3)} .. ${phi_hi.toPrecision(3)})`;
    } else {
      legend += "<br>Phi: not available (view with --rnd DIR)";
    }
    $("chartLegend").innerHTML = legend;
    state.chartImage = chartCtx.getImageData(0, 0, w, h);
    state.chartX = x;
  }

  function drawCursor(s) {
    chartCtx.putImageData(state.chartImage, 0, 0);
    chartCtx.strokeStyle = "#ffffff"; chartCtx.lineWidth = 1;
    const X = Math.round(state.chartX(s)) + 0.5;
    chartCtx.beginPath(); chartCtx.moveTo(X, 0); chartCtx.lineTo(X, chart.height); chartCtx.stroke();
  }

  function draw() {
    const ep = current(), s = state.step;
    drawGround();
    drawTrails(ep, s);
    drawShots(ep, s);
    for (let i = 0; i < N; i++) drawUnit(unitAt(ep, s, i));
    drawPushes(ep, s);
    drawHover(ep, s);
    panel(ep, s);
    drawCursor(s);
    $("scrub").value = s;
    $("stepLabel").textContent = `step ${s} / ${ep.steps}`;
    $("play").innerHTML = state.playing ? "&#10074;&#10074; pause" : "&#9654; play";
  }

  function stepTo(k) {
    state.step = Math.max(1, Math.min(current().steps, Math.round(k)));
    draw();
    return state.step;
  }

  function selectEpisode(i) {
    state.episode = Math.max(0, Math.min(DATA.episodes.length - 1, i));
    const ep = current();
    $("scrub").max = ep.steps;
    $("episode").value = state.episode;
    $("meta").textContent = `${DATA.scenario}; episode ${ep.raw.index} (seed ${ep.raw.seed}), ${ep.steps} steps, ${ep.raw.outcome[ep.steps - 1]}; victims: ${DATA.victimSource}; traitors: ${DATA.traitorBehaviour}`;
    drawChart(ep);
    state.step = 1;
    draw();
  }

  let last = null, carry = 0;
  function tick(now) {
    if (!state.playing) { last = null; return; }
    if (last !== null) {
      carry += (now - last) / 1000 * state.speed;
      if (carry >= 1) {
        const advance = Math.floor(carry);
        carry -= advance;
        stepTo(state.step + advance);
        if (state.step >= current().steps) { state.playing = false; draw(); return; }
      }
    }
    last = now;
    requestAnimationFrame(tick);
  }

  function play() {
    if (state.playing) return;
    if (state.step >= current().steps) stepTo(1);
    state.playing = true; carry = 0; last = null;
    draw();
    requestAnimationFrame(tick);
  }

  function pause() {
    state.playing = false;
    draw();
  }

  // Controls.
  // A clicked button gives the focus back, so that space stays the page's play key.
  const button = (id, action) => { $(id).onclick = (e) => { e.currentTarget.blur(); action(); }; };
  button("play", () => (state.playing ? pause() : play()));
  button("back", () => { pause(); stepTo(state.step - 1); });
  button("fwd", () => { pause(); stepTo(state.step + 1); });
  $("scrub").oninput = (e) => { pause(); stepTo(Number(e.target.value)); };
  $("speed").onchange = (e) => { state.speed = Number(e.target.value); };
  const picker = $("episode");
  DATA.episodes.forEach((ep, i) => {
    const option = document.createElement("option");
    option.value = i;
    option.textContent = `${ep.index} (seed ${ep.seed}, ${ep.outcome[ep.steps - 1]})`;
    picker.appendChild(option);
  });
  picker.onchange = (e) => { pause(); selectEpisode(Number(e.target.value)); };
  if (DATA.episodes.length < 2) $("episodePick").style.display = "none";
  document.addEventListener("keydown", (e) => {
    // Pickers and the scrubber keep their own keys (the scrubber's arrows step through oninput).
    const on = e.target.tagName;
    if (on === "SELECT" || (on === "INPUT" && e.key !== " ")) return;
    if (e.key === " ") { e.preventDefault(); state.playing ? pause() : play(); }
    else if (e.key === "ArrowRight") { e.preventDefault(); pause(); stepTo(state.step + 1); }
    else if (e.key === "ArrowLeft") { e.preventDefault(); pause(); stepTo(state.step - 1); }
    else if (e.key === "Home") { pause(); stepTo(1); }
    else if (e.key === "End") { pause(); stepTo(current().steps); }
  });
  map.addEventListener("mousemove", (e) => {
    const box = map.getBoundingClientRect();
    const x = (e.clientX - box.left) * map.width / box.width / SCALE;
    const y = MAP - (e.clientY - box.top) * map.height / box.height / SCALE;
    let best = -1, bestDistance = 1.0;
    for (let i = 0; i < N; i++) {
      const u = unitAt(current(), state.step, i);
      const d = Math.hypot(u.x - x, u.y - y);
      if (u.alive && d < bestDistance) { best = i; bestDistance = d; }
    }
    if (best !== state.hovered) {
      state.hovered = best;
      if (best < 0) $("hover").textContent = "Point at a unit for its sight (9) and attack (6) circles.";
      draw();
    }
  });
  map.addEventListener("mouseleave", () => { state.hovered = -1; draw(); });
  $("legend").innerHTML =
    `<span class="key" style="background:${COLOURS.victim};border-radius:5px"></span>victims (${V})` +
    `<span class="key" style="background:${COLOURS.traitor};transform:rotate(45deg)"></span>traitors (${T})` +
    `<span class="key" style="background:${COLOURS.enemy}"></span>enemies (${E})<br>` +
    "bars: health above, cooldown below; lines: the step's shots (brighter, later tick); " +
    "arrows: pushes of the collision pass (magenta: by a traitor); trails: the last steps. " +
    "Keys: space play/pause, arrows step, Home/End.";

  window.turncoatView = {
    get episodeCount() { return DATA.episodes.length; },
    get episode() { return state.episode; },
    get frameCount() { return current().steps; },
    get step() { return state.step; },
    get playing() { return state.playing; },
    stepTo, selectEpisode, play, pause,
    setSpeed(stepsPerSecond) { state.speed = stepsPerSecond; },
    // Every unit after the current step: exact kernel values (raw bits, integers).
    units() { const ep = current(); return Array.from({ length: N }, (_, i) => unitAt(ep, state.step, i)); },
    // Where unit i is drawn, in canvas pixels.
    canvasPoint(i) { const u = unitAt(current(), state.step, i); return [px(u.x), py(u.y)]; },
    // Milliseconds from the navigation's start to the first frame drawn, and of those the
    // player's own (decoding and drawing).
    firstFrameMs: null,
    scriptMs: null,
  };
  selectEpisode(0);
  window.turncoatView.firstFrameMs = performance.now();
  window.turncoatView.scriptMs = window.turncoatView.firstFrameMs - scriptStart;
  document.body.dataset.ready = "1";
})();
