// hilstand live view: the overview of every run and, with ?run=ID, that run's
// figures, growing as the server sends its rows over Server-Sent Events
// (drivers/web/server.h). Nothing else is fetched; the only request that
// changes anything is POST /stop, sent with the token from this page's URL.
// For tests: every chart's container carries data-points (x values drawn),
// <body> data-snapshot="1" once the run's rows arrived, data-updates (row
// events applied) and data-first-draw-ms; the run's header carries
// data-verdict, data-prediction-t and data-state.
(function () {
  'use strict';

  const params = new URLSearchParams(location.search);
  const token = params.get('token') || '';
  const runParam = params.get('run');
  const runId = runParam !== null && /^[0-9]+$/.test(runParam) ? Number(runParam) : null;
  const root = document.getElementById('live');
  const PALETTE = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b', '#e377c2'];
  const EVENT_COLORS = { relay_switch: '#6a3d9a', detection: '#ff7f00', cutoff: '#e31a1c', error: '#b15928',
    throttle_rejection: '#a6761d', reconnect: '#1f78b4' };
  const EVENT_SHORT = { relay_switch: 'R', detection: 'D', cutoff: 'C', error: 'E', throttle_rejection: 'T', reconnect: 'L' };

  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined) continue;
      if (k === 'class') e.className = v;
      else if (k === 'text') e.textContent = v;
      else if (k.startsWith('data-')) e.setAttribute(k, v);
      else e[k] = v;
    }
    for (const c of children) if (c !== null && c !== undefined) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    return e;
  }
  function num(v, digits) { return v === null || v === undefined || Number.isNaN(v) ? '–' : Number(v).toFixed(digits); }
  function clock(s) {
    if (s === null || s === undefined) return '–';
    const m = Math.floor(s / 60), r = s - 60 * m;
    return `${m}:${r < 10 ? '0' : ''}${r.toFixed(1)}`;
  }
  function rgba(hex, a) {
    const n = parseInt(hex.slice(1), 16);
    return `rgba(${(n >> 16) & 255},${(n >> 8) & 255},${n & 255},${a})`;
  }
  function withToken(path) {
    if (!token) return path;
    return path + (path.includes('?') ? '&' : '?') + 'token=' + encodeURIComponent(token);
  }

  // ---------- stop ----------
  const stopStatus = el('div', { id: 'stop-status', class: 'stopstatus' });
  // Two clicks: the first arms the button for 5 s, the second sends the stop.
  function stopButton(label, run) {
    const b = el('button', { class: 'stop', text: label, title: token ? 'Stop safely, as Ctrl-C does' : 'Needs the token: open the address hilstand printed' });
    if (run !== null) b.setAttribute('data-stop-run', run); else b.setAttribute('data-stop-all', '1');
    let armed = null;
    b.addEventListener('click', async () => {
      if (!armed) {
        b.textContent = 'Confirm stop';
        b.classList.add('armed');
        armed = setTimeout(() => { armed = null; b.textContent = label; b.classList.remove('armed'); }, 5000);
        return;
      }
      clearTimeout(armed);
      armed = null;
      b.textContent = label;
      b.classList.remove('armed');
      const headers = token ? { 'X-Hilstand-Token': token } : {};
      try {
        const r = await fetch(run === null ? '/stop' : `/stop?run=${run}`, { method: 'POST', headers });
        stopStatus.textContent = `${r.ok ? 'stop accepted' : 'stop refused'} (${r.status}): ${await r.text()}`;
        stopStatus.setAttribute('data-status', r.status);
      } catch (e) {
        stopStatus.textContent = `stop not sent: ${e}`;
        stopStatus.setAttribute('data-status', 'error');
      }
    });
    return b;
  }

  // ---------- overview ----------
  const overviewBox = el('div', { id: 'overview' });
  const head = el('div', { class: 'sub' });
  let overview = null;

  function verdictCell(r) {
    if (!r.verdict && r.first_unsafe_s !== undefined) return el('span', { class: 'verdict-unsafe', text: `unsafe from ${num(r.first_unsafe_s, 0)} s` });
    if (!r.verdict) return el('span', { class: 'meh', text: '–' });
    return el('span', { class: `verdict-${r.verdict}`, text: `${r.verdict}${r.p_complete === null || r.p_complete === undefined ? '' : ` (P ${num(100 * r.p_complete, 0)} %)`}` });
  }
  function parasiticCell(r) {
    if (r.detected) return el('span', { class: 'bad', text: `detected, R_p ${num(r.rp_estimate_ohm, 2)} Ω` });
    if (r.rp_estimate_ohm !== undefined && r.rp_estimate_ohm !== null) return `seen: R_p ${num(r.rp_estimate_ohm, 2)} Ω (ep. ${r.rp_episode})`;
    return r.state === 'running' ? 'none detected' : '–';
  }
  function relayCell(r) {
    // The last sample's relay; after the end the stop has opened it (see the events).
    if (r.relay_closed === undefined || r.state !== 'running') return '–';
    return r.relay_closed ? `closed ${num(r.rp_connected_ohm, 1)} Ω` : 'open';
  }
  function alarmCell(r) {
    if (!r.alarm_count) return r.state === 'running' || r.samples ? 'none' : '–';
    const last = r.alarms[0];
    return el('span', { class: 'bad', text: `${r.alarm_count}: ${last.kind} at ${num(last.t, 1)} s ${last.detail}` });
  }

  function renderOverview() {
    const O = overview;
    head.textContent = `${O.served_by} · ${O.db} · ${O.runs.filter((r) => r.state === 'running').length} running` +
      (O.can_stop ? '' : ' · read-only: this server cannot stop runs');
    const t = el('table', { class: 'runs' });
    t.append(el('tr', {}, ...['run', 'experiment', 'state', 'elapsed', 'remaining', 'pack voltages (V)', 'verdict', 'predicted EOD (s)',
      'parasitic load', 'relay', 'alarms', ''].map((h) => el('th', { text: h }))));
    const shown = runId === null ? O.runs.slice().reverse() : O.runs.filter((r) => r.id === runId);
    for (const r of shown) {
      const link = el('a', { href: withToken(`/?run=${r.id}`), text: String(r.id) });
      const stop = O.can_stop && r.state === 'running' ? stopButton('Stop', r.id) : '';
      const tr = el('tr', { class: `state-${r.state}`, 'data-run': r.id, 'data-state': r.state, 'data-verdict': r.verdict || '' },
        el('td', {}, link), el('td', { text: r.name }), el('td', { text: r.state, title: r.reason }),
        el('td', { class: 'num', text: clock(r.elapsed_s) }), el('td', { class: 'num', text: r.state === 'running' ? clock(r.remaining_s) : '–' }),
        el('td', { class: 'num', text: r.pack_v ? r.pack_v.map((v) => num(v, 2)).join(' ') : '–' }),
        el('td', {}, verdictCell(r)), el('td', { class: 'num', text: num(r.eod_median_s, 0) }),
        el('td', {}, parasiticCell(r)), el('td', { text: relayCell(r) }), el('td', {}, alarmCell(r)), el('td', {}, stop));
      t.append(tr);
    }
    overviewBox.replaceChildren(t);
    if (runId !== null) {
      const r = O.runs.find((x) => x.id === runId);
      if (!r) runHeader.textContent = `There is no run ${runId} in ${O.db} (or it is not among the runs listed).`;
      if (r) {
        runHeader.setAttribute('data-state', r.state);
        runHeader.setAttribute('data-verdict', r.verdict || '');
        runHeader.setAttribute('data-p-complete', r.p_complete === undefined || r.p_complete === null ? '' : r.p_complete);
        runHeader.setAttribute('data-prediction-t', r.prediction_t === undefined ? '' : r.prediction_t);
        runHeader.textContent = `Run ${r.id}: ${r.name} — ${r.state}${r.reason ? ` (${r.reason})` : ''}`;
      }
    }
    stopAllBox.replaceChildren(O.can_stop && O.runs.some((r) => r.state === 'running') ? stopButton('Stop all runs', null) : '');
  }

  // ---------- a run's figures ----------
  const runHeader = el('h2', { id: 'run-header' });
  const stopAllBox = el('span', { class: 'stopall' });
  const charts = [];
  let R = null;  // the run's rows, appended as they come
  let drawPending = false;

  function eventsPlugin() {
    return { hooks: { draw: [(u) => {
      if (!R) return;
      const ctx = u.ctx, top = u.bbox.top, bottom = u.bbox.top + u.bbox.height;
      ctx.save();
      ctx.lineWidth = Math.max(1, devicePixelRatio);
      ctx.setLineDash([5 * devicePixelRatio, 4 * devicePixelRatio]);
      ctx.font = `${10 * devicePixelRatio}px sans-serif`;
      for (const ev of R.events) {
        if (!EVENT_SHORT[ev.kind]) continue;
        const x = u.valToPos(ev.t, 'x', true);
        if (x < u.bbox.left || x > u.bbox.left + u.bbox.width) continue;
        ctx.strokeStyle = ctx.fillStyle = EVENT_COLORS[ev.kind];
        ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, bottom); ctx.stroke();
        ctx.fillText(EVENT_SHORT[ev.kind], x + 2 * devicePixelRatio, top + 10 * devicePixelRatio);
      }
      ctx.restore();
    }] } };
  }

  // spec: {id, title, yLabel, xLabel, series:[{label, color, width, dash, points, noLine}], bands:[[a, b, color]], data: () => [...], yRange}
  function chart(parent, spec) {
    const fig = el('div', { class: 'figure', 'data-chart': spec.id, 'data-points': 0 });
    fig.append(el('div', { class: 'figtitle', text: spec.title }));
    if (spec.caption) fig.append(el('div', { class: 'figcap', text: spec.caption }));
    const target = el('div');
    fig.append(target);
    parent.append(fig);
    const series = [{ label: spec.xLabel || 'time (s)' }].concat(spec.series.map((s) => ({
      label: s.label, stroke: s.color, width: s.width === undefined ? 1.5 : s.width, dash: s.dash, spanGaps: true,
      points: s.points ? { show: true, size: s.points, fill: s.color } : { show: false },
      paths: s.noLine ? () => null : undefined,
    })));
    const scales = { x: { time: false } };
    if (spec.yRange) scales.y = { range: spec.yRange };
    const width = Math.max(480, Math.min(root.clientWidth - 40, 1220));
    const u = new uPlot({ width, height: spec.height || 260, series, scales,
      axes: [{ label: spec.xLabel || 'time (s)' }, { label: spec.yLabel, size: 60, values: (u, vals) => vals.map((v) => (v === null ? '' : String(+v.toPrecision(4)))) }],
      bands: (spec.bands || []).map(([a, b, color]) => ({ series: [a, b], fill: color })),
      cursor: { sync: { key: 'run' }, drag: { x: true, y: false } },
      plugins: [eventsPlugin()] }, spec.data(), target);
    charts.push({ u, fig, spec });
  }

  // For the latency benchmark: [first new sample's run time, last one's, wall-clock ms when drawn], the last 2000 draws.
  const drawLog = [];
  window.hilstandDrawLog = drawLog;
  let undrawnFrom = null;

  function redraw() {
    drawPending = false;
    for (const c of charts) {
      const d = c.spec.data();
      c.u.setData(d);
      c.fig.setAttribute('data-points', d[0].length);
    }
    const ts = R.samples.t || [];
    if (undrawnFrom !== null && ts.length) {
      const entry = [undrawnFrom, ts[ts.length - 1]];
      // uPlot draws in a microtask queued by setData; this one runs after it.
      queueMicrotask(() => {
        entry.push(performance.timeOrigin + performance.now());
        drawLog.push(entry);
        if (drawLog.length > 2000) drawLog.shift();
      });
    }
    undrawnFrom = null;
    document.body.setAttribute('data-drawn-at', Date.now());
    // From navigation start to the run's figures first drawn with its rows (the page-load benchmark reads it).
    if (!document.body.hasAttribute('data-first-draw-ms')) document.body.setAttribute('data-first-draw-ms', Math.round(performance.now()));
  }
  function scheduleDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(redraw);
  }

  function append(target, source) {
    for (const [k, v] of Object.entries(source)) {
      if (!Array.isArray(v)) continue;
      if (!target[k]) target[k] = [];
      for (const x of v) target[k].push(x);
    }
  }
  function appendRows(rows) {
    if (undrawnFrom === null && rows.samples.t && rows.samples.t.length) undrawnFrom = rows.samples.t[0];
    append(R.samples, rows.samples);
    for (const e of rows.estimates) {
      let p = R.estimates.find((x) => x.pack === e.pack);
      if (!p) { p = { pack: e.pack, t: [], soc: [], std: [] }; R.estimates.push(p); R.estimates.sort((a, b) => a.pack - b.pack); }
      append(p, e);
    }
    append(R.predictions, rows.predictions);
    append(R.parasitic, rows.parasitic);
    for (const e of rows.events) R.events.push(e);
  }

  function buildRun(snapshot) {
    R = { info: snapshot.info, samples: {}, estimates: [], predictions: {}, parasitic: {}, events: [] };
    appendRows(snapshot);
    for (const c of charts) c.u.destroy();
    charts.length = 0;
    figures.replaceChildren();
    const I = R.info, packs = I.packs;
    const S = () => R.samples, P = () => R.predictions, Q = () => R.parasitic;
    const col = (o, k) => o[k] || [];
    chart(figures, { id: 'voltage', title: 'Pack voltages (Fig. 10 top)', yLabel: 'voltage (V)',
      series: Array.from({ length: packs }, (_, n) => ({ label: `B${n + 1} (V)`, color: PALETTE[n % PALETTE.length] })),
      data: () => [col(S(), 't'), ...Array.from({ length: packs }, (_, n) => col(S(), `v${n + 1}`))] });
    // SOC with ±2σ: the packs' estimates share their times (one per pack per sample).
    const socSeries = [], socBands = [];
    for (let n = 0; n < packs; n++) {
      const c = PALETTE[n % PALETTE.length];
      socSeries.push({ label: `B${n + 1} +2σ`, color: rgba(c, 0.3), width: 0.5 }, { label: `B${n + 1} SOC`, color: c },
        { label: `B${n + 1} −2σ`, color: rgba(c, 0.3), width: 0.5 });
      socBands.push([1 + 3 * n, 3 + 3 * n, rgba(c, 0.15)]);
    }
    chart(figures, { id: 'soc', title: 'SOC estimates with ±2σ band (Fig. 10 bottom)', yLabel: 'SOC', series: socSeries, bands: socBands,
      data: () => {
        const first = R.estimates[0] || { t: [] };
        const out = [first.t];
        for (let n = 0; n < packs; n++) {
          const e = R.estimates[n] || { soc: [], std: [] }, len = first.t.length;
          const soc = e.soc.slice(0, len), std = e.std.slice(0, len);
          while (soc.length < len) { soc.push(null); std.push(null); }
          out.push(soc.map((s, k) => (s === null || std[k] === null ? null : s + 2 * std[k])), soc,
            soc.map((s, k) => (s === null || std[k] === null ? null : s - 2 * std[k])));
        }
        return out;
      } });
    chart(figures, { id: 'pred-soc', title: 'Predicted SOC at end of mission, min/median/max (Fig. 11 top)', yLabel: 'SOC at EOM', xLabel: 'prediction time (s)',
      bands: [[1, 3, rgba(PALETTE[0], 0.15)]],
      series: [{ label: 'max', color: rgba(PALETTE[0], 0.6), width: 1 }, { label: 'median', color: PALETTE[0], points: 5 }, { label: 'min', color: rgba(PALETTE[0], 0.6), width: 1 }],
      data: () => [col(P(), 't'), col(P(), 'soc_max'), col(P(), 'soc_med'), col(P(), 'soc_min')] });
    chart(figures, { id: 'pred-eod', title: 'Predicted time of end of discharge, min/median/max (Fig. 11 bottom)', yLabel: 'EOD (s)', xLabel: 'prediction time (s)',
      bands: [[1, 3, rgba(PALETTE[3], 0.15)]],
      series: [{ label: 'max', color: rgba(PALETTE[3], 0.6), width: 1 }, { label: 'median', color: PALETTE[3], points: 5 }, { label: 'min', color: rgba(PALETTE[3], 0.6), width: 1 }],
      data: () => [col(P(), 't'), col(P(), 'eod_max'), col(P(), 'eod_med'), col(P(), 'eod_min')] });
    const byVerdict = (v) => col(P(), 'p').map((p, n) => (P().verdict[n] === v ? p : null));
    chart(figures, { id: 'probability', title: 'Probability of completion and verdict', yLabel: 'P(complete)', xLabel: 'prediction time (s)', yRange: [0, 1.02], height: 200,
      series: [{ label: 'P(complete)', color: '#555', width: 1 }, { label: 'safe', color: '#17803d', points: 7, noLine: true },
        { label: 'uncertain', color: '#d4a017', points: 7, noLine: true }, { label: 'unsafe', color: '#b42318', points: 7, noLine: true }],
      data: () => [col(P(), 't'), col(P(), 'p'), byVerdict('safe'), byVerdict('uncertain'), byVerdict('unsafe')] });
    const up = I.upper_fraction, lo = I.lower_fraction;
    chart(figures, { id: 'power', title: `Battery power, measured and the flight plan's demand ±${num(100 * up, 0)} % (Fig. 6)`, yLabel: 'power (W)',
      caption: `Flight plan: ${I.plan}`, bands: I.has_plan ? [[2, 4, rgba(PALETTE[1], 0.1)]] : [],
      series: [{ label: 'measured (W)', color: PALETTE[0], width: 1 }, { label: `plan +${num(100 * up, 0)} %`, color: rgba(PALETTE[1], 0.6), width: 1, dash: [5, 3] },
        { label: 'plan median (W)', color: PALETTE[1] }, { label: `plan −${num(100 * lo, 0)} %`, color: rgba(PALETTE[1], 0.6), width: 1, dash: [5, 3] }],
      data: () => {
        const wp = col(S(), 'wp');
        return [col(S(), 't'), col(S(), 'w'), wp.map((p) => (p === null ? null : p * (1 + up))), wp, wp.map((p) => (p === null ? null : p * (1 - lo)))];
      } });
    chart(figures, { id: 'parasitic', title: 'Parasitic resistance estimate from detection on (Figs. 7b, 8)', yLabel: 'R_p (Ω)',
      series: [{ label: 'R_p running median (Ω)', color: PALETTE[2], width: 2 }, { label: 'connected (Ω)', color: '#888', width: 1, dash: [4, 3] }],
      data: () => [col(Q(), 't'), col(Q(), 'r_p_med'), col(Q(), 't').map((t) => connectedAt(t))] });
    renderEvents();
    document.body.setAttribute('data-snapshot', '1');
    redraw();
  }

  // The resistance the stand had switched in at run time t (from the samples).
  function connectedAt(t) {
    const ts = R.samples.t || [];
    let lo = 0, hi = ts.length;
    while (lo < hi) { const m = (lo + hi) >> 1; if (ts[m] <= t) lo = m + 1; else hi = m; }
    return lo > 0 ? R.samples.rp[lo - 1] : null;
  }

  const eventsBox = el('div', { id: 'events' });
  function renderEvents() {
    const t = el('table', {});
    t.append(el('tr', {}, el('th', { text: 'time (s)' }), el('th', { text: 'kind' }), el('th', { text: 'detail' })));
    for (const e of R.events.slice().reverse()) t.append(el('tr', { class: `ev-${e.kind}` }, el('td', { class: 'num', text: num(e.t, 1) }), el('td', { text: e.kind }), el('td', { text: e.detail })));
    eventsBox.replaceChildren(el('h3', { text: `Events (${R.events.length})` }), t);
  }

  // ---------- the page ----------
  const figures = el('div', { id: 'figures' });
  const conn = el('span', { id: 'connection', class: 'meh', text: 'connecting…' });
  root.append(el('h1', {}, el('a', { href: withToken('/'), text: 'hilstand live' }), ' ', conn, ' ', stopAllBox), head, stopStatus);
  if (!token) root.append(el('div', { class: 'warn', text: 'Opened without the token: the page shows the runs, but Stop will be refused. Open the address hilstand printed on its terminal to be able to stop.' }));
  if (runId !== null) root.append(runHeader);
  root.append(overviewBox);
  if (runId !== null) root.append(figures, eventsBox);

  let updates = 0;
  const source = new EventSource(withToken(runId === null ? '/events' : `/events?run=${runId}`));
  source.addEventListener('open', () => { conn.textContent = 'live'; conn.className = 'ok'; });
  source.addEventListener('error', () => { conn.textContent = 'disconnected, retrying…'; conn.className = 'bad'; });
  source.addEventListener('overview', (e) => { overview = JSON.parse(e.data); renderOverview(); });
  source.addEventListener('snapshot', (e) => buildRun(JSON.parse(e.data)));
  source.addEventListener('rows', (e) => {
    if (!R) return;
    appendRows(JSON.parse(e.data));
    document.body.setAttribute('data-updates', ++updates);
    renderEvents();
    scheduleDraw();
  });
})();
