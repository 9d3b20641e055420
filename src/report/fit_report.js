// hilstand fit report: for each data set the measured and modelled terminal
// voltage over time with the residual below (the paper's Figs. 4-5), and the
// fitted parameters. Drawn with uPlot (inlined above) from the JSON embedded in
// this file; no network access. <body data-report-ready="1"> when all are drawn.
(function () {
  'use strict';
  const D = JSON.parse(document.getElementById('report-data').textContent);
  const root = document.getElementById('report');
  const el = (tag, attrs, text) => {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    return e;
  };
  const fmt = (v, unit) => (v === null || v === undefined ? '-' : `${Number(v).toPrecision(6)}${unit ? ' ' + unit : ''}`);
  const mv = (v) => `${(1000 * v).toFixed(2)} mV`;

  root.appendChild(el('p', { class: 'sub' },
    `${D.generated_by}; ${D.solver}. RMSE ${mv(D.rmse_v)} over every data set (start ${mv(D.start_rmse_v)}).`));

  root.appendChild(el('h2', {}, 'Parameters'));
  const table = el('table');
  const head = el('tr');
  for (const h of ['parameter', 'start', 'fitted', '±1σ', 'identifiable']) head.appendChild(el('th', {}, h));
  table.appendChild(head);
  for (const p of D.params) {
    const tr = el('tr');
    tr.appendChild(el('td', {}, p.name));
    tr.appendChild(el('td', { class: 'num' }, fmt(p.start, p.unit)));
    tr.appendChild(el('td', { class: 'num' }, fmt(p.fitted, p.unit)));
    tr.appendChild(el('td', { class: 'num' }, fmt(p.sigma, p.unit)));
    tr.appendChild(el('td', { class: p.identifiable ? 'ok' : 'bad' }, p.identifiable ? 'yes' : `no: ${p.why}`));
    table.appendChild(tr);
  }
  root.appendChild(table);

  const width = () => Math.max(480, Math.min(1230, root.clientWidth - 20));
  // ?selftest: each figure says how many points it drew and how many pixels
  // of its plot area are not background (the browser test reads them).
  const selftest = /[?&]selftest\b/.test(location.search);
  const counted = {
    draw: [(u) => {
      let points = 0;
      for (let s = 1; s < u.data.length; s++) for (const y of u.data[s]) if (y !== null && y !== undefined) points++;
      const fig = u.root.parentNode;
      fig.setAttribute('data-points-drawn', points);
      if (selftest) {
        const b = u.bbox, img = u.ctx.getImageData(b.left, b.top, b.width, b.height).data;
        let ink = 0;
        for (let k = 3; k < img.length; k += 4) if (img[k] > 0) ink++;
        fig.setAttribute('data-ink-pixels', ink);
      }
    }],
  };
  let drawn = 0;
  D.sets.forEach((s, k) => {
    root.appendChild(el('h2', {}, `${s.name}: RMSE ${mv(s.rmse_v)}`));
    const shown = s.t.length < s.rows ? `; ${s.t.length} of its ${s.rows} rows drawn (the lowest and highest of each stretch kept)` : '';
    root.appendChild(el('p', { class: 'sub' }, `${s.source}, sha256 ${s.sha256}${shown}`));
    const fig1 = el('div', { class: 'figure', id: `fit-voltage-${k}` });
    fig1.appendChild(el('div', { class: 'figtitle' }, 'Terminal voltage, measured and modelled'));
    root.appendChild(fig1);
    const sync = uPlot.sync(`fit-${k}`);
    new uPlot({
      width: width(), height: 300,
      cursor: { sync: { key: sync.key } },
      scales: { x: { time: false } },
      axes: [{ label: 'time (s)' }, { label: 'voltage (V)' }],
      hooks: counted,
      series: [{ label: 't (s)' },
        { label: 'measured (V)', stroke: '#1f77b4', width: 1.5 },
        { label: 'model (V)', stroke: '#d62728', width: 1.5, dash: [6, 3] }],
    }, [s.t, s.measured_v, s.modelled_v], fig1);
    const fig2 = el('div', { class: 'figure', id: `fit-residual-${k}` });
    fig2.appendChild(el('div', { class: 'figtitle' }, 'Residual, model minus measured'));
    root.appendChild(fig2);
    new uPlot({
      width: width(), height: 180,
      cursor: { sync: { key: sync.key } },
      scales: { x: { time: false } },
      axes: [{ label: 'time (s)' }, { label: 'residual (mV)' }],
      hooks: counted,
      series: [{ label: 't (s)' }, { label: 'residual (mV)', stroke: '#444', width: 1 }],
    }, [s.t, s.residual_v.map((v) => (v === null ? null : 1000 * v))], fig2);
    drawn += 2;
  });
  document.body.setAttribute('data-charts', String(drawn));
  document.body.setAttribute('data-report-ready', '1');
})();
