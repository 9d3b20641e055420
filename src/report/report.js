// hilstand report: draws the figures from the JSON embedded in this file with
// uPlot (inlined above). No network access. Every chart's container carries
// data-points-drawn (the data points uPlot drew in the visible range, summed
// over its series) so a headless browser can check that each chart drew its data;
// <body data-report-ready="1" data-render-ms="..."> when all are drawn.
(function () {
  'use strict';

  const t0 = performance.now();
  const D = JSON.parse(document.getElementById('report-data').textContent);
  const selftest = /[?&]selftest\b/.test(location.search);
  // ?eager (and ?selftest) draws every chart at once instead of as it scrolls into view.
  const eager = selftest || /[?&]eager\b/.test(location.search);
  const pending = new Map();
  let firstBatch = true;
  const observer = eager ? null : new IntersectionObserver((entries) => {
    for (const e of entries) {
      if (!e.isIntersecting || !pending.has(e.target)) continue;
      pending.get(e.target)();
      pending.delete(e.target);
      observer.unobserve(e.target);
    }
    if (firstBatch) {
      firstBatch = false;
      queueMicrotask(() => document.body.setAttribute('data-first-screen-ms', Math.round(performance.now())));
    }
  }, { rootMargin: '800px 0px' });
  const root = document.getElementById('report');
  const charts = [];
  const PALETTE = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22'];
  const EVENT_COLORS = {
    relay_switch: '#6a3d9a', detection: '#ff7f00', cutoff: '#e31a1c', error: '#b15928',
    throttle_rejection: '#a6761d', reconnect: '#1f78b4', state_change: '#9aa3ad', info: '#9aa3ad',
  };
  const MARKED_KINDS = new Set(['relay_switch', 'detection', 'cutoff', 'error', 'throttle_rejection', 'reconnect']);

  // ---------- small DOM helpers ----------
  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined) continue;
      if (k === 'class') e.className = v;
      else if (k === 'text') e.textContent = v;
      else if (k.startsWith('data-')) e.setAttribute(k, v);
      else e[k] = v;
    }
    for (const c of children) {
      if (c === null || c === undefined) continue;
      e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return e;
  }
  function num(v, digits) {
    if (v === null || v === undefined || Number.isNaN(v)) return '–';
    return Number(v).toFixed(digits === undefined ? 3 : digits);
  }
  function table(headers, rows, numericFrom) {
    const t = el('table');
    t.append(el('tr', {}, ...headers.map((h) => el('th', { text: h }))));
    for (const r of rows) {
      const tr = el('tr');
      r.forEach((c, i) => {
        const td = el('td', { class: i >= (numericFrom === undefined ? 99 : numericFrom) ? 'num' : '' });
        if (c instanceof Node) td.append(c); else td.textContent = c === null || c === undefined ? '–' : String(c);
        tr.append(td);
      });
      t.append(tr);
    }
    return t;
  }
  function yesno(v) {
    if (v === null || v === undefined) return el('span', { class: 'meh', text: 'n/a' });
    return el('span', { class: v ? 'ok' : 'bad', text: v ? 'yes' : 'no' });
  }
  function rgba(hex, a) {
    const n = parseInt(hex.slice(1), 16);
    return `rgba(${(n >> 16) & 255},${(n >> 8) & 255},${n & 255},${a})`;
  }
  function runLabel(run) { return `run ${run.info.id} ${run.info.name}`; }

  // ---------- charts ----------
  function lowerBound(xs, v) {
    let lo = 0, hi = xs.length;
    while (lo < hi) { const m = (lo + hi) >> 1; if (xs[m] < v) lo = m + 1; else hi = m; }
    return lo;
  }

  // Vertical lines at event times (relay switches, detections, cut-off, errors).
  function eventsPlugin(events, info) {
    return {
      hooks: {
        draw: [(u) => {
          if (!events.length) return;
          const ctx = u.ctx, top = u.bbox.top, bottom = u.bbox.top + u.bbox.height;
          ctx.save();
          ctx.lineWidth = Math.max(1, devicePixelRatio);
          ctx.setLineDash([5 * devicePixelRatio, 4 * devicePixelRatio]);
          ctx.font = `${10 * devicePixelRatio}px sans-serif`;
          for (const ev of events) {
            const x = u.valToPos(ev.t, 'x', true);
            if (x < u.bbox.left || x > u.bbox.left + u.bbox.width) continue;
            ctx.strokeStyle = ev.color;
            ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, bottom); ctx.stroke();
            ctx.fillStyle = ev.color;
            ctx.fillText(ev.short, x + 2 * devicePixelRatio, top + 10 * devicePixelRatio);
          }
          ctx.restore();
        }],
        setCursor: [(u) => {
          if (!events.length || u.cursor.left === undefined || u.cursor.left < 0) { info.textContent = ''; return; }
          let best = null, bestPx = 6;
          for (const ev of events) {
            const d = Math.abs(u.valToPos(ev.t, 'x') - u.cursor.left);
            if (d < bestPx) { best = ev; bestPx = d; }
          }
          info.textContent = best ? `${num(best.t, 1)} s  ${best.label}` : '';
        }],
      },
    };
  }

  // Counts what was drawn: the non-null points of each shown series within the x range.
  function countPlugin(container) {
    return {
      hooks: {
        draw: [(u) => {
          const xs = u.data[0];
          const i0 = lowerBound(xs, u.scales.x.min), i1 = lowerBound(xs, u.scales.x.max + 1e-9);
          let points = 0, series = 0;
          for (let s = 1; s < u.series.length; s++) {
            if (!u.series[s].show) continue;
            const ys = u.data[s];
            let n = 0;
            for (let i = i0; i < i1; i++) if (ys[i] !== null && ys[i] !== undefined) n++;
            points += n;
            if (n > 0) series++;
          }
          container.setAttribute('data-points-drawn', points);
          container.setAttribute('data-series-drawn', series);
          // Where the first series' line is broken: a null between two drawn points, on a chart that does not span gaps.
          let breaks = 0;
          if (u.series.length > 1 && !u.series[1].spanGaps) {
            let drawn = false, gap = false;
            for (let i = i0; i < i1; i++) {
              if (u.data[1][i] === null || u.data[1][i] === undefined) { gap = drawn; continue; }
              if (gap) breaks++;
              gap = false;
              drawn = true;
            }
          }
          container.setAttribute('data-line-breaks', breaks);
          if (selftest) {
            // Ink: pixels of the plot area that are not background (proves the canvas has lines on it).
            const b = u.bbox, img = u.ctx.getImageData(b.left, b.top, b.width, b.height).data;
            let ink = 0;
            for (let k = 3; k < img.length; k += 4) if (img[k] > 0) ink++;
            container.setAttribute('data-ink-pixels', ink);
          }
        }],
      },
    };
  }

  // A PNG of the figure for slides and papers: the title, the canvas, a legend, on white.
  function exportPng(u, title, fileName) {
    const dpr = devicePixelRatio || 1, src = u.ctx.canvas;
    const shown = u.series.slice(1).map((s, i) => ({ s, i: i + 1 })).filter(({ s }) => s.show && s.label && !s._minor);
    const lineH = 18 * dpr, titleH = 26 * dpr;
    const perRow = Math.max(1, Math.floor(src.width / (190 * dpr)));
    const legendH = Math.ceil(shown.length / perRow) * lineH + 8 * dpr;
    const c = document.createElement('canvas');
    c.width = src.width; c.height = src.height + titleH + legendH;
    const ctx = c.getContext('2d');
    ctx.fillStyle = '#fff'; ctx.fillRect(0, 0, c.width, c.height);
    ctx.fillStyle = '#1d2329'; ctx.font = `bold ${14 * dpr}px sans-serif`; ctx.fillText(title, 8 * dpr, 18 * dpr);
    ctx.drawImage(src, 0, titleH);
    ctx.font = `${11 * dpr}px sans-serif`;
    shown.forEach(({ s }, k) => {
      const x = 8 * dpr + (k % perRow) * 190 * dpr, y = titleH + src.height + 4 * dpr + Math.floor(k / perRow) * lineH + lineH / 2;
      ctx.strokeStyle = typeof s.stroke === 'function' ? s.stroke(u, 0) : (s._stroke || '#000');
      ctx.lineWidth = 2 * dpr; ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + 18 * dpr, y); ctx.stroke();
      ctx.fillStyle = '#1d2329'; ctx.fillText(s.label, x + 24 * dpr, y + 4 * dpr);
    });
    c.toBlob((blob) => {
      const a = el('a', { href: URL.createObjectURL(blob), download: fileName + '.png' });
      document.body.append(a); a.click(); a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    }, 'image/png');
  }

  // spec: {id, title, caption, x, series:[{label, data, color, width, dash, fill, points, scale}],
  //        bands:[[upperIndex, lowerIndex, color]], yLabel, y2Label, events, yRange, syncKey, height}
  function chart(parent, spec) {
    const fig = el('div', { class: 'figure', 'data-chart': spec.id, 'data-points-drawn': 0, 'data-series-drawn': 0 });
    const btn = el('button', { class: 'png', text: 'PNG', title: 'Download this figure as a PNG image' });
    const info = el('div', { class: 'eventinfo' });
    fig.append(el('div', { class: 'figtitle', text: spec.title }), btn);
    if (spec.caption) fig.append(el('div', { class: 'figcap', text: spec.caption }));
    const target = el('div');
    fig.append(target, info);
    parent.append(fig);
    const usesY2 = spec.series.some((s) => s.scale === 'y2');
    const series = [{ label: spec.xLabel || 'time (s)', value: (u, v) => (v === null ? '–' : num(v, 1)) }];
    for (const s of spec.series) {
      series.push({
        label: s.label,
        scale: s.scale || 'y',
        stroke: s.color,
        _stroke: s.color,
        _minor: !!s.minor,
        width: s.width === undefined ? 1.5 : s.width,
        dash: s.dash,
        fill: s.fill,
        spanGaps: !spec.gaps,  // gaps: a null breaks the line (the data has a gap there)
        points: s.points ? { show: true, size: s.points, fill: s.color } : { show: false },
        paths: s.points && s.noLine ? () => null : undefined,
        value: (u, v) => (v === null || v === undefined ? '–' : num(v, s.digits === undefined ? 3 : s.digits)),
      });
    }
    const axes = [{ label: spec.xLabel || 'time (s)' }, { label: spec.yLabel, scale: 'y', size: 60 }];
    if (usesY2) axes.push({ label: spec.y2Label, scale: 'y2', side: 1, grid: { show: false }, size: 60 });
    const scales = { x: { time: false } };
    if (spec.yRange) scales.y = { range: spec.yRange };
    const width = Math.max(480, Math.min(root.clientWidth - 40, 1220));
    const opts = {
      width, height: spec.height || 300, series, axes, scales,
      bands: (spec.bands || []).map(([a, b, color]) => ({ series: [a, b], fill: color })),
      cursor: { sync: spec.syncKey ? { key: spec.syncKey } : undefined, drag: { x: true, y: false } },
      legend: { live: true },
      plugins: [eventsPlugin(spec.events || [], info), countPlugin(fig)],
    };
    const data = [spec.x, ...spec.series.map((s) => s.data)];
    const build = () => {
      const u = new uPlot(opts, data, target);
      target.style.minHeight = '';
      btn.addEventListener('click', () => exportPng(u, spec.title, spec.id));
      charts.push({ u, fig });
    };
    if (eager || fig.getBoundingClientRect().top < window.innerHeight + 800) {
      build();  // on the first screen: drawn before the page's load event
    } else {
      // Drawn when scrolled near, so a campaign of 50 charts opens at once.
      target.style.minHeight = `${(spec.height || 300) + 60}px`;
      pending.set(fig, build);
      observer.observe(fig);
    }
  }

  function eventMarks(run, color) {
    return run.events.filter((e) => MARKED_KINDS.has(e.kind)).map((e) => ({
      t: e.t, color: color || EVENT_COLORS[e.kind] || '#666',
      short: { relay_switch: 'R', detection: 'D', cutoff: 'C', error: 'E', throttle_rejection: 'T', reconnect: 'L' }[e.kind] || '•',
      label: `${color ? runLabel(run) + ': ' : ''}${e.kind} ${e.detail}`,
    }));
  }

  // Aligns tables [x, y1, y2...] on the union of their x values (times are rounded to 1 ms).
  function join(tables) {
    if (tables.length === 1) return tables[0];
    return uPlot.join(tables);
  }

  // The parasitic estimates exist only while a load is detected: a null point
  // between two episodes (or across any silence longer than gapS) breaks each
  // line there, so no line is drawn where no load was connected.
  function withBreaks(t, episode, columns, gapS) {
    const out = { t: [], columns: columns.map(() => []) };
    for (let j = 0; j < t.length; j++) {
      if (j > 0 && (episode[j] !== episode[j - 1] || t[j] - t[j - 1] > gapS)) {
        out.t.push((t[j - 1] + t[j]) / 2);
        out.columns.forEach((c) => c.push(null));
      }
      out.t.push(t[j]);
      columns.forEach((c, n) => out.columns[n].push(c[j]));
    }
    return out;
  }

  // ---------- sections ----------
  // Which analysis of the run the estimates, predictions and detections come from.
  function analysisLabel(i) {
    const a = i.analysis;
    if (!a) return 'live';
    const others = a.count > 1 ? ` (of ${a.count})` : '';
    return a.kind === 'live' ? `${a.id} live${others}` : `${a.id} ${a.name}, re-analysis of ${a.created_at_utc}${others}`;
  }

  // Each episode of a parasitic load: its estimate and its span.
  function describeEpisodes(r) {
    const eps = r.episodes || [];
    if (!eps.length) return '–';
    return eps.map((e) => `${e.r_p === null ? '–' : num(e.r_p, 3)} Ω ${num(e.t0, 1)}–${num(e.t1, 1)} s`).join('; ');
  }

  function header() {
    const sub = `${D.runs.length} run${D.runs.length === 1 ? '' : 's'} from ${D.db_path}` +
      (D.generated_by ? `, made by ${D.generated_by}` : '');
    root.append(el('div', { class: 'sub', text: sub }));
    for (const w of D.warnings) root.append(el('div', { class: 'warn', text: w }));
    const rows = D.runs.map((r) => {
      const i = r.info, m = r.metrics;
      const link = el('a', { href: `#run-${i.id}`, text: String(i.id) });
      const tr = [link, i.name, i.campaign_position === null ? '–' : i.campaign_position, i.stand_identity,
        (i.battery || '(see experiment)'),
        i.hilstand_version, i.outcome, i.reason, m.result, num(r.samples.t.length ? r.samples.t[r.samples.t.length - 1] : null, 1),
        m.first_unsafe_s === null ? '–' : num(m.first_unsafe_s, 1), r.detection_time_s === null ? '–' : num(r.detection_time_s, 1),
        describeEpisodes(r), analysisLabel(i)];
      return tr;
    });
    root.append(el('h2', { text: 'Runs' }));
    const t = table(['run', 'experiment', 'pos.', 'stand', 'battery', 'hilstand', 'outcome', 'reason', 'mission',
      'duration (s)', 'first unsafe (s)', 'detection (s)', 'R_p per episode', 'analysis'], rows, 99);
    D.runs.forEach((r, k) => t.rows[k + 1].classList.add(`outcome-${r.info.outcome}`));
    root.append(t);
  }

  function metricsSection() {
    const M = D.metrics;
    root.append(el('h2', { text: 'Prognostic metrics' }));
    root.append(el('div', { class: 'sub', text:
      `End-of-discharge (EOD) metrics for runs that reached the cut-off (Saxena et al. 2010): error = predicted median EOD − true EOD ` +
      `(positive: too late); alpha-lambda accuracy with alpha = ${M.alpha}, lambda = ${M.lambda} (predicted RUL within ` +
      `(1 ± alpha) of the true RUL at t_lambda = t_P + lambda (t_EOD − t_P)); prognostic horizon with bounds ± ${M.ph_alpha} × t_EOD, ` +
      `from the first prediction after which all stay within. Verdicts: "safe" is right when the mission completed, "unsafe" when it did not.` }));
    const rows = M.runs.map((m) => {
      const e = m.eod;
      return [m.run_id, m.name, m.result, m.predictions, m.verdicts.right, m.verdicts.wrong, m.verdicts.undecided,
        m.first_unsafe_s === null ? '–' : num(m.first_unsafe_s, 1),
        e ? num(e.true_eod_s, 1) : '–', e ? num(e.mean_abs_error_s, 1) : '–',
        e ? num(e.t_lambda_s, 1) : '–', e ? yesno(e.alpha_lambda_ok) : '–',
        e ? (e.prognostic_horizon_s === null ? 'none' : num(e.prognostic_horizon_s, 1)) : '–'];
    });
    root.append(table(['run', 'experiment', 'mission', 'predictions', 'verdicts right', 'wrong', 'undecided',
      'first unsafe (s)', 'true EOD (s)', 'mean |EOD error| (s)', 't_lambda (s)', 'alpha-lambda', 'PH (s)'], rows, 3));
    const C = M.calibration;
    root.append(el('h3', { text: 'Calibration of the completion probability' }));
    root.append(el('div', { class: 'sub', text:
      `Over ${C.count} predictions of runs with a known result (consecutive predictions of one run are not independent). ` +
      `Brier score ${num(C.brier_score, 4)} (0 is perfect, 0.25 is a constant 50 %). Verdicts over all: ` +
      `${M.verdicts.right} right, ${M.verdicts.wrong} wrong, ${M.verdicts.undecided} undecided.` }));
    root.append(table(['probability bin', 'predictions', 'mean predicted', 'observed completed'],
      C.bins.map((b) => [`${num(b.lower, 1)}–${num(b.upper, 1)}`, b.count, num(b.mean_probability, 3), num(b.observed_fraction, 3)]), 1));
  }

  // A run's pack voltages, v1 .. vN (N >= 2), in string order.
  function packVoltages(S) {
    const out = [];
    for (let n = 1; S[`v${n}`] !== undefined; ++n) out.push(S[`v${n}`]);
    return out;
  }

  function overlaySection() {
    const sec = el('section', { id: 'campaign' });
    root.append(sec);
    sec.append(el('h2', { text: 'All runs overlaid' }));
    const sync = 'campaign';
    const marks = [].concat(...D.runs.map((r, k) => eventMarks(r, PALETTE[k % PALETTE.length]).filter((e) => !e.label.includes('state_change'))));
    // Fig. 10 top: pack voltages.
    {
      const tables = D.runs.map((r) => [r.samples.t, ...packVoltages(r.samples)]);
      const j = join(tables);
      const series = [];
      let col = 1;
      D.runs.forEach((r, k) => {
        const c = PALETTE[k % PALETTE.length];
        packVoltages(r.samples).forEach((_, n) => {
          series.push({ label: `${runLabel(r)} B${n + 1} (V)`, data: j[col++], color: c, width: 1, dash: n ? [6, 3] : undefined });
        });
      });
      chart(sec, { id: 'campaign-voltage', title: 'Pack voltages, every run (Fig. 10 top)', yLabel: 'voltage (V)',
        caption: 'Solid B1, dashed B2 (and any further packs). Drag to zoom, double-click to reset; markers: R relay, D detection, C cut-off.',
        x: j[0], series, events: marks, syncKey: sync });
    }
    // Fig. 10 bottom: SOC estimates with +-2 sigma bands.
    {
      const tables = [], index = [];
      D.runs.forEach((r, k) => r.estimates.forEach((e) => {
        tables.push([e.t, e.soc.map((s, i) => (s === null || e.std[i] === null ? null : s + 2 * e.std[i])), e.soc,
          e.soc.map((s, i) => (s === null || e.std[i] === null ? null : s - 2 * e.std[i]))]);
        index.push({ r, k, pack: e.pack });
      }));
      if (tables.length) {
        const j = join(tables);
        const series = [], bands = [];
        index.forEach(({ r, k, pack }, n) => {
          const c = PALETTE[k % PALETTE.length];
          series.push({ minor: true, label: `${runLabel(r)} B${pack} +2σ`, data: j[1 + 3 * n], color: rgba(c, 0.25), width: 0.5 });
          series.push({ label: `${runLabel(r)} B${pack} SOC`, data: j[2 + 3 * n], color: c, width: 1.2, dash: pack === 2 ? [6, 3] : undefined, digits: 4 });
          series.push({ minor: true, label: `${runLabel(r)} B${pack} −2σ`, data: j[3 + 3 * n], color: rgba(c, 0.25), width: 0.5 });
          bands.push([1 + 3 * n, 3 + 3 * n, rgba(c, 0.12)]);
        });
        chart(sec, { id: 'campaign-soc', title: 'SOC estimates with ±2σ band, every run (Fig. 10 bottom)', yLabel: 'SOC',
          x: j[0], series, bands, events: marks, syncKey: sync });
      }
    }
    // Fig. 11: prediction bounds across runs.
    for (const [key, title, y, digits] of [['soc', 'Predicted SOC at end of mission, min/median/max (Fig. 11 top)', 'SOC at EOM', 4],
      ['eod', 'Predicted time of end of discharge, min/median/max (Fig. 11 bottom)', 'EOD (s)', 1]]) {
      const runs = D.runs.filter((r) => r.predictions.t.length);
      if (!runs.length) continue;
      const j = join(runs.map((r) => [r.predictions.t, r.predictions[key + '_max'], r.predictions[key + '_med'], r.predictions[key + '_min']]));
      const series = [], bands = [];
      runs.forEach((r, n) => {
        const c = PALETTE[D.runs.indexOf(r) % PALETTE.length];
        series.push({ minor: true, label: `${runLabel(r)} max`, data: j[1 + 3 * n], color: rgba(c, 0.5), width: 0.8, digits });
        series.push({ label: `${runLabel(r)} median`, data: j[2 + 3 * n], color: c, width: 1.5, points: 3, digits });
        series.push({ minor: true, label: `${runLabel(r)} min`, data: j[3 + 3 * n], color: rgba(c, 0.5), width: 0.8, digits });
        bands.push([1 + 3 * n, 3 + 3 * n, rgba(c, 0.1)]);
      });
      chart(sec, { id: `campaign-pred-${key}`, title, yLabel: y, xLabel: 'prediction time (s)', x: j[0], series, bands, syncKey: sync });
    }
    // Figs. 7-8: the R_p estimate of each run.
    {
      const runs = D.runs.filter((r) => r.parasitic.t.length && r.parasitic.r_p_med.some((v) => v !== null));
      if (runs.length) {
        const j = join(runs.map((r) => [r.parasitic.t, r.parasitic.r_p_med]));
        chart(sec, { id: 'campaign-rp', title: 'Parasitic resistance estimate (running median) from detection on (Figs. 7-8)',
          yLabel: 'R_p (Ω)', x: j[0], series: runs.map((r, n) => ({ label: `${runLabel(r)} R_p`, data: j[1 + n],
            color: PALETTE[D.runs.indexOf(r) % PALETTE.length], digits: 3 })), syncKey: sync });
      }
    }
  }

  function runSection(r, k) {
    const i = r.info;
    const sec = el('section', { id: `run-${i.id}` });
    root.append(sec);
    sec.append(el('h2', { text: `Run ${i.id}: ${i.name}` }));
    const kv = [['experiment', `${i.name} (${i.experiment_path || 'no file'})`], ['experiment sha256', i.experiment_sha256],
      ['campaign', i.campaign_id === null ? '–' : `${i.campaign_id} ${i.campaign_name} #${i.campaign_position}`],
      ['stand', i.stand_identity], ['battery', (i.battery || '(see the experiment file below)')],
      ['hilstand version', i.hilstand_version], ['started / ended (UTC)', `${i.started_at_utc} / ${i.ended_at_utc || '–'}`],
      ['seed', i.seed === null ? '–' : i.seed], ['outcome', `${i.outcome}: ${i.reason}`], ['mission', r.metrics.result],
      ['cut-off at', r.cutoff_time_s === null ? '–' : `${num(r.cutoff_time_s, 1)} s`],
      ['parasitic load detected at', r.detection_time_s === null ? '–' : `${num(r.detection_time_s, 1)} s`],
      ['parasitic load episodes', describeEpisodes(r)],
      ['analysis', analysisLabel(i)]];
    if (i.analysis && i.analysis.kind !== 'live') kv.push(['analysis settings', JSON.stringify(i.analysis.settings)]);
    const t = el('table', { class: 'kv' });
    for (const [a, b] of kv) t.append(el('tr', {}, el('th', { text: a }), el('td', { text: b })));
    sec.append(t);
    if (i.experiment_text) sec.append(el('details', {}, el('summary', { text: 'Experiment file as run' }), el('pre', { text: i.experiment_text })));

    const sync = `run-${i.id}`, marks = eventMarks(r), id = (s) => `run${i.id}-${s}`;
    const S = r.samples;
    chart(sec, { id: id('voltage'), title: 'Pack voltages (Fig. 10 top)', yLabel: 'voltage (V)', x: S.t, syncKey: sync, events: marks,
      series: packVoltages(S).map((v, n) => ({ label: `B${n + 1} (V)`, data: v, color: PALETTE[n % PALETTE.length], digits: 3 })) });
    if (r.estimates.length) {
      const j = join(r.estimates.map((e) => [e.t, e.soc.map((s, n) => (s === null || e.std[n] === null ? null : s + 2 * e.std[n])), e.soc,
        e.soc.map((s, n) => (s === null || e.std[n] === null ? null : s - 2 * e.std[n]))]));
      const series = [], bands = [];
      r.estimates.forEach((e, n) => {
        const c = PALETTE[n % PALETTE.length];
        series.push({ minor: true, label: `B${e.pack} +2σ`, data: j[1 + 3 * n], color: rgba(c, 0.3), width: 0.5, digits: 4 });
        series.push({ label: `B${e.pack} SOC`, data: j[2 + 3 * n], color: c, digits: 4 });
        series.push({ minor: true, label: `B${e.pack} −2σ`, data: j[3 + 3 * n], color: rgba(c, 0.3), width: 0.5, digits: 4 });
        bands.push([1 + 3 * n, 3 + 3 * n, rgba(c, 0.15)]);
      });
      chart(sec, { id: id('soc'), title: 'SOC estimates with ±2σ band (Fig. 10 bottom)', yLabel: 'SOC', x: j[0], series, bands, syncKey: sync, events: marks });
    }
    const P = r.predictions;
    if (P.t.length) {
      chart(sec, { id: id('pred-soc'), title: 'Predicted SOC at end of mission (Fig. 11 top)', yLabel: 'SOC at EOM', xLabel: 'prediction time (s)',
        x: P.t, syncKey: sync, events: marks, bands: [[1, 3, rgba(PALETTE[0], 0.15)]],
        series: [{ label: 'max', data: P.soc_max, color: rgba(PALETTE[0], 0.6), width: 1, digits: 4 },
          { label: 'median', data: P.soc_med, color: PALETTE[0], points: 4, digits: 4 },
          { label: 'min', data: P.soc_min, color: rgba(PALETTE[0], 0.6), width: 1, digits: 4 }] });
      const series = [{ label: 'max', data: P.eod_max, color: rgba(PALETTE[3], 0.6), width: 1, digits: 1 },
        { label: 'median', data: P.eod_med, color: PALETTE[3], points: 4, digits: 1 },
        { label: 'min', data: P.eod_min, color: rgba(PALETTE[3], 0.6), width: 1, digits: 1 }];
      let caption = 'End of discharge: the predicted run time of the first pack reaching the cut-off, or the end of the plan.';
      if (r.cutoff_time_s !== null) {
        const a = D.metrics.alpha, te = r.cutoff_time_s;
        series.push({ label: 'true EOD', data: P.t.map(() => te), color: '#000', width: 1, dash: [2, 2], digits: 1 });
        series.push({ label: `+${a * 100}% RUL cone`, data: P.t.map((t) => t + (1 + a) * (te - t)), color: '#888', width: 1, dash: [6, 4], digits: 1 });
        series.push({ label: `−${a * 100}% RUL cone`, data: P.t.map((t) => t + (1 - a) * (te - t)), color: '#888', width: 1, dash: [6, 4], digits: 1 });
        caption += ` The cone is the alpha-lambda accuracy zone, alpha = ${a}.`;
      }
      chart(sec, { id: id('pred-eod'), title: 'Predicted time of end of discharge (Fig. 11 bottom)', yLabel: 'EOD (s)', xLabel: 'prediction time (s)',
        caption, x: P.t, syncKey: sync, events: marks, bands: [[1, 3, rgba(PALETTE[3], 0.15)]], series });
      const byVerdict = (v) => P.p.map((p, n) => (P.verdict[n] === v ? p : null));
      chart(sec, { id: id('probability'), title: 'Probability of completion and verdict', yLabel: 'P(complete)', xLabel: 'prediction time (s)',
        x: P.t, syncKey: sync, events: marks, yRange: [0, 1.02], height: 220,
        series: [{ label: 'P(complete)', data: P.p, color: '#555', width: 1, digits: 3 },
          { label: 'safe', data: byVerdict('safe'), color: '#17803d', points: 6, noLine: true, digits: 3 },
          { label: 'uncertain', data: byVerdict('uncertain'), color: '#d4a017', points: 6, noLine: true, digits: 3 },
          { label: 'unsafe', data: byVerdict('unsafe'), color: '#b42318', points: 6, noLine: true, digits: 3 }] });
    }
    const W = r.power;
    const hasPlan = W.predicted_w.length > 0;
    {
      const series = [{ label: 'measured (W)', data: W.measured_w, color: PALETTE[0], width: 1, digits: 1 }];
      const bands = [];
      if (hasPlan) {
        series.push({ label: `predicted +${W.upper_fraction * 100}% (W)`, data: W.predicted_w.map((p) => (p === null ? null : p * (1 + W.upper_fraction))), color: rgba(PALETTE[1], 0.6), width: 1, dash: [5, 3], digits: 1 });
        series.push({ label: 'predicted (W)', data: W.predicted_w, color: PALETTE[1], width: 1.5, digits: 1 });
        series.push({ label: `predicted −${W.lower_fraction * 100}% (W)`, data: W.predicted_w.map((p) => (p === null ? null : p * (1 - W.lower_fraction))), color: rgba(PALETTE[1], 0.6), width: 1, dash: [5, 3], digits: 1 });
        bands.push([2, 4, rgba(PALETTE[1], 0.1)]);
      }
      chart(sec, { id: id('power'), title: 'Battery power, measured and predicted from the flight plan (Fig. 6 top)', yLabel: 'power (W)',
        caption: `Measured: string voltage × battery current. Flight plan: ${W.flight_plan}.`, x: S.t, series, bands, syncKey: sync, events: marks });
      const eseries = [{ label: 'measured (Wh)', data: W.measured_wh, color: PALETTE[0], digits: 2 }];
      const ebands = [];
      if (hasPlan) {
        eseries.push({ label: `predicted +${W.upper_fraction * 100}% (Wh)`, data: W.predicted_wh.map((e) => (e === null ? null : e * (1 + W.upper_fraction))), color: rgba(PALETTE[1], 0.6), width: 1, dash: [5, 3], digits: 2 });
        eseries.push({ label: 'predicted (Wh)', data: W.predicted_wh, color: PALETTE[1], digits: 2 });
        eseries.push({ label: `predicted −${W.lower_fraction * 100}% (Wh)`, data: W.predicted_wh.map((e) => (e === null ? null : e * (1 - W.lower_fraction))), color: rgba(PALETTE[1], 0.6), width: 1, dash: [5, 3], digits: 2 });
        ebands.push([2, 4, rgba(PALETTE[1], 0.1)]);
      }
      chart(sec, { id: id('energy'), title: 'Battery energy, measured and predicted (Fig. 6 bottom)', yLabel: 'energy (Wh)',
        x: S.t, series: eseries, bands: ebands, syncKey: sync, events: marks });
    }
    const Q = r.parasitic;
    if (Q.t.length) {
      const B = withBreaks(Q.t, Q.episode, [Q.i_p, Q.r_p, Q.r_p_med, Q.episode], 1.0);
      const [iP, rP, rPMed, episodeAt] = B.columns;
      chart(sec, { id: id('parasitic-current'), title: 'Parasitic current estimate (Fig. 7a)', yLabel: 'i_p (A)', x: B.t, syncKey: sync, events: marks,
        gaps: true, series: [{ label: 'i_p (A)', data: iP, color: PALETTE[4], width: 1, digits: 4 }] });
      if (Q.r_p.some((v) => v !== null)) {
        const med = Q.r_p_med.filter((v) => v !== null);
        const top = med.length ? 3 * Math.max(...med) : null;  // the instantaneous ratio spikes right after detection
        chart(sec, { id: id('parasitic-resistance'), title: 'Parasitic resistance estimate from detection on (Figs. 7b, 8)', yLabel: 'R_p (Ω)',
          x: B.t, syncKey: sync, events: marks, yRange: top ? [0, top] : undefined, gaps: true,
          series: [{ label: 'R_p sample (Ω)', data: rP, color: rgba(PALETTE[2], 0.5), width: 0.8, digits: 3 }].concat(
            // One median per episode of the load, so a load that comes and goes is not drawn as one line.
            (r.episodes.length > 1 ? r.episodes : [null]).map((e, n) => ({
              label: e ? `R_p running median, episode ${e.episode} (Ω)` : 'R_p running median (Ω)',
              data: e ? rPMed.map((v, j) => (episodeAt[j] === e.episode ? v : null)) : rPMed,
              color: PALETTE[(2 + 3 * n) % PALETTE.length], width: 2, digits: 3 }))) });
      }
    }
    if (r.events.length) {
      sec.append(el('h3', { text: 'Event log' }));
      sec.append(table(['time (s)', 'kind', 'detail'], r.events.map((e) => [num(e.t, 1), e.kind, e.detail]), 99));
    }
    if (P.t.length) {
      sec.append(el('details', {}, el('summary', { text: `Predictions (${P.t.length})` }),
        table(['time (s)', 'SOC EOM min', 'median', 'max', 'EOD min (s)', 'median', 'max', 'verdict', 'P(complete)'],
          P.t.map((t, n) => [num(t, 1), num(P.soc_min[n], 4), num(P.soc_med[n], 4), num(P.soc_max[n], 4),
            num(P.eod_min[n], 1), num(P.eod_med[n], 1), num(P.eod_max[n], 1), P.verdict[n], num(P.p[n], 3)]), 1)));
    }
    const e = r.metrics.eod;
    if (e && e.points.length) {
      sec.append(el('details', {}, el('summary', { text: 'EOD prediction error at each prediction time' }),
        table(['time (s)', 'predicted EOD (s)', 'error (s)', 'true RUL (s)', 'predicted RUL (s)', 'relative error', 'in alpha cone', 'in PH bounds', 'bounds contain truth'],
          e.points.map((p) => [num(p.time_s, 1), num(p.eod_median_s, 1), num(p.error_s, 1), num(p.true_rul_s, 1), num(p.predicted_rul_s, 1),
            num(p.relative_error, 3), yesno(p.in_alpha_cone), yesno(p.in_ph_bounds), yesno(p.bounds_contain_truth)]), 1)));
    }
  }

  header();
  if (D.runs.length > 1) {
    root.append(el('div', { class: 'runnav' }, 'Jump to: ', el('a', { href: '#campaign', text: 'all runs' }),
      ...D.runs.map((r) => el('a', { href: `#run-${r.info.id}`, text: `run ${r.info.id}` }))));
  }
  metricsSection();
  if (D.runs.length > 1) overlaySection();
  D.runs.forEach(runSection);

  // uPlot commits its first draw in a microtask queued when each chart was made;
  // this one runs after them, so it times the page from navigation start to
  // every chart drawn. The ready marker waits for a frame as well.
  document.body.setAttribute('data-charts', charts.length + pending.size);
  queueMicrotask(() => {
    document.body.setAttribute('data-render-ms', Math.round(performance.now() - t0));
    document.body.setAttribute('data-load-ms', Math.round(performance.now()));
  });
  requestAnimationFrame(() => requestAnimationFrame(() => document.body.setAttribute('data-report-ready', '1')));
})();
