// The epsqc plant console: one page, all data through /api/v1 with the session cookie
// (docs/console.md). Everything it shows is put into the page as text (textContent, never
// innerHTML), so a serial or a station name a station sent can never become markup.
'use strict';
(() => {
  const main = document.getElementById('main');
  const ROLE_RANK = {viewer: 0, station: 1, engineer: 2, admin: 3};
  const state = {session: null};

  // ------------------------------------------------------------------------------------------
  // DOM

  // h('a', {href: '#/x', class: 'c'}, 'text', child, ...): an element; strings become text
  // nodes; `on*` attributes take functions; null/false children are skipped.
  function h(tag, attrs, ...children) {
    const el = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k.startsWith('on') && typeof v === 'function')
        el.addEventListener(k.slice(2), v);
      else if (k === 'class')
        el.className = v;
      else if (k === 'dataset')
        Object.assign(el.dataset, v);
      else if (v === true)
        el.setAttribute(k, '');
      else
        el.setAttribute(k, String(v));
    }
    append(el, children);
    return el;
  }
  // Children as h() takes them: nodes, or text; null, undefined and false are nothing (never the
  // text "null", which the DOM's own append and replaceChildren would make of them); a missing
  // number (NaN) or an object that is not a node is shown as "–" (and logged: it is a bug).
  function append(el, children) {
    for (const c of [children].flat(Infinity)) {
      if (c === null || c === undefined || c === false) continue;
      if (c instanceof Node) {
        el.append(c);
      } else if ((typeof c === 'number' && !Number.isFinite(c)) || typeof c === 'object') {
        console.error('epsqc console: a missing value would be shown as text:', c);
        el.append(document.createTextNode('–'));
      } else {
        el.append(document.createTextNode(String(c)));
      }
    }
    return el;
  }
  // el's children replaced by `children` (as h() takes them); add(): appended.
  function fill(el, ...children) {
    el.replaceChildren();
    return append(el, children);
  }
  function add(el, ...children) {
    return append(el, children);
  }
  function page(title, ...children) {
    document.title = title + ' · epsqc';
    fill(main, h('h1', {}, title), ...children);
    main.focus({preventScroll: true});
  }
  function table(headers, rows, opts = {}) {
    const numeric = new Set(opts.numeric || []);
    return h(
        'table', {class: opts.class},
        opts.caption ? h('caption', {class: 'muted'}, opts.caption) : null,
        h('thead', {},
          h('tr', {},
            headers.map(
                (t, i) => h('th', {scope: 'col', class: numeric.has(i) ? 'num' : null}, t)))),
        h('tbody', {},
          rows.map(
              (r) => h(
                  'tr', {},
                  r.map((c, i) => h('td', {class: numeric.has(i) ? 'num' : null}, orDash(c)))))));
  }
  function verdictCell(v) {
    return v ? h('span', {class: 'verdict-' + v}, v) : '–';
  }
  // A value that may be missing, as a cell or text shows it: "–" for null, undefined, NaN.
  function orDash(v) {
    return v === null || v === undefined || (typeof v === 'number' && !Number.isFinite(v)) ? '–' :
                                                                                             v;
  }
  // A count (or "–"), never "undefined".
  function count(v) {
    return typeof v === 'number' && Number.isFinite(v) ? String(v) : '–';
  }
  // "sp-eps-paper v2", without a missing half.
  function versionText(profile, version) {
    return (profile || '–') + (version !== null && version !== undefined ? ' v' + version : '');
  }
  // An audit entry's details in words: "previous: –, version: 1"; nested objects as key paths.
  function detailsText(d, prefix = '') {
    if (d === null || d === undefined) return prefix ? prefix + ': –' : '';
    if (typeof d !== 'object') return (prefix ? prefix + ': ' : '') + String(d);
    if (Array.isArray(d))
      return (prefix ? prefix + ': ' : '') + d.map((x) => (x === null ? '–' : typeof x === 'object' ? JSON.stringify(x) : String(x))).join(', ');
    return Object.entries(d)
        .map(([k, v]) => detailsText(v, prefix ? prefix + '.' + k : k))
        .filter(Boolean)
        .join('; ');
  }
  function fmt(x, digits = 4) {
    if (typeof x === 'string') return x || '–';
    if (typeof x !== 'number' || !Number.isFinite(x)) return '–';
    if (x === 0) return '0';
    const a = Math.abs(x);
    if (a >= 1e5 || a < 1e-3) return x.toExponential(digits - 1);
    return Number(x.toPrecision(digits)).toString();
  }
  function pct(x) {
    return typeof x !== 'number' || !Number.isFinite(x) ? '–' : (100 * x).toFixed(1) + ' %';
  }
  function localTime(iso) {
    if (!iso) return '–';
    const d = new Date(iso);
    return Number.isNaN(d.getTime()) ? iso : d.toLocaleString();
  }
  function toast(text, isError) {
    const el = document.getElementById('status');
    el.textContent = text;
    el.className = 'toast' + (isError ? ' error' : '');
    el.hidden = false;
    clearTimeout(toast.timer);
    toast.timer = setTimeout(() => {
      el.hidden = true;
    }, isError ? 9000 : 4000);
  }
  // An error as a person reads it: what the daemon said and, when the field it names is a
  // control of `form`, which control to change.
  function errorBox(e, form) {
    const control = form && e.field ? form.querySelector('[name="' + CSS.escape(e.field) + '"]') : null;
    const label = control && control.closest('label') ?
        control.closest('label').firstChild.textContent.trim() :
        '';
    const field = e.field && !label ? ' (' + e.field + ')' : '';
    return h(
        'p', {class: 'error', role: 'alert'},
        (e.status ? e.status + ' ' : '') + (e.message || 'the request failed') + field,
        label ? h('span', {class: 'hint'}, ' — change ' + label + ' and try again.') : null);
  }
  function can(role) {
    return state.session && ROLE_RANK[state.session.role] >= ROLE_RANK[role];
  }

  // ------------------------------------------------------------------------------------------
  // API

  class ApiError extends Error {
    constructor(status, code, message, field) {
      super(message);
      this.status = status;
      this.code = code;
      this.field = field;
    }
  }
  // One call to the daemon. Changes carry the session's CSRF token; a lost session goes to
  // the log-in page and comes back here.
  async function api(method, path, body) {
    const headers = {Accept: 'application/json'};
    const init = {method, headers, credentials: 'same-origin'};
    if (method !== 'GET') {
      headers['X-CSRF-Token'] = state.session ? state.session.csrf_token : '';
      if (body !== undefined) {
        headers['Content-Type'] = 'application/json';
        init.body = JSON.stringify(body);
      }
    }
    const res = await fetch(path, init);
    if (res.status === 401) {
      location.assign('/login?next=' + encodeURIComponent('/' + location.hash));
      throw new ApiError(401, 'unauthorized', 'the session has ended: log in again');
    }
    const text = await res.text();
    let data = null;
    try {
      data = text ? JSON.parse(text) : null;
    } catch (e) {
      data = null;
    }
    if (!res.ok) {
      const err = (data && data.error) || {};
      throw new ApiError(
          res.status, err.code || 'http_' + res.status, err.message || ('HTTP ' + res.status),
          err.field || '');
    }
    return data;
  }
  function qs(params) {
    const u = new URLSearchParams();
    for (const [k, v] of Object.entries(params))
      if (v !== '' && v !== null && v !== undefined) u.set(k, v);
    const s = u.toString();
    return s ? '?' + s : '';
  }
  // A datetime-local value (the browser's local time) as ISO-8601 UTC, or ''.
  function isoFromLocal(v) {
    if (!v) return '';
    const d = new Date(v);
    return Number.isNaN(d.getTime()) ? '' : d.toISOString();
  }
  function localFromIso(iso) {
    if (!iso) return '';
    const d = new Date(iso);
    if (Number.isNaN(d.getTime())) return '';
    const p = (n) => String(n).padStart(2, '0');
    return d.getFullYear() + '-' + p(d.getMonth() + 1) + '-' + p(d.getDate()) + 'T' +
        p(d.getHours()) + ':' + p(d.getMinutes());
  }

  // Units picked on the units page for the lab or a teach-in: measurement ids with their
  // serial, kept for this browser tab.
  const picked = {
    load() {
      try {
        return JSON.parse(sessionStorage.getItem('epsqc.picked') || '[]');
      } catch (e) {
        return [];
      }
    },
    save(list) {
      sessionStorage.setItem('epsqc.picked', JSON.stringify(list.slice(0, 1000)));
    },
    has(id) {
      return this.load().some((p) => p.id === id);
    },
    toggle(row, on) {
      const list = this.load().filter((p) => p.id !== row.id);
      if (on) list.push({id: row.id, serial: row.serial, test: row.test, profile: row.profile});
      this.save(list);
    },
    clear() {
      this.save([]);
    },
  };

  // ------------------------------------------------------------------------------------------
  // Charts (uPlot)

  const COLORS =
      ['#0b5cad', '#c21d1d', '#1a7f37', '#8250df', '#bf8700', '#57606a', '#e16f24', '#0a7ea4'];
  function chartWidth(el) {
    return Math.max(360, Math.min(1300, (el.clientWidth || main.clientWidth || 900) - 10));
  }
  // A uPlot chart in a figure with a caption; `opts` are uPlot's, `data` its columns.
  function chart(title, opts, data, height = 260) {
    const fig = h(
        'figure', {class: 'chart', role: 'group', 'aria-label': title}, h('figcaption', {}, title));
    // Drawn once the figure is in the page (uPlot measures its container).
    requestAnimationFrame(() => {
      const o = Object.assign({width: chartWidth(fig), height, legend: {live: false}}, opts);
      const plot = new uPlot(o, data, fig);
      fig.epsqcPlot = plot;
      fig.dataset.series = String(data.length - 1);
      fig.dataset.points = String(data[0].length);
      fig.dataset.drawn = '1';
    });
    return fig;
  }
  const bars = uPlot.paths && uPlot.paths.bars ? uPlot.paths.bars({size: [0.7, 60]}) : undefined;
  const noLine = () => null;

  // ------------------------------------------------------------------------------------------
  // Router

  const routes = [];
  function route(pattern, render) {
    routes.push({re: new RegExp('^' + pattern + '$'), render});
  }
  async function navigate() {
    document.getElementById('status').hidden = true;
    const hash = location.hash.replace(/^#/, '') || '/units';
    const [path, query] = hash.split('?');
    const params = Object.fromEntries(new URLSearchParams(query || ''));
    for (const a of document.querySelectorAll('[data-nav]')) {
      if (path.startsWith('/' + a.dataset.nav) ||
          (a.dataset.nav === 'units' && path.startsWith('/unit/')))
        a.setAttribute('aria-current', 'page');
      else
        a.removeAttribute('aria-current');
    }
    for (const r of routes) {
      const m = path.match(r.re);
      if (!m) continue;
      try {
        await r.render(params, ...m.slice(1).map(decodeURIComponent));
      } catch (e) {
        page('Something went wrong', errorBox(e));
      }
      return;
    }
    page('Not found', h('p', {}, 'No page ' + path + '. ', h('a', {href: '#/units'}, 'Units')));
  }
  function go(path, params) {
    location.hash = '#' + path + (params ? qs(params) : '');
  }

  // ------------------------------------------------------------------------------------------
  // Units

  route('/units', async (p) => {
    const form = h(
        'form', {class: 'filters', 'aria-label': 'Search units'},
        field(
            'Serial (prefix)',
            h('input', {name: 'serial_prefix', value: p.serial_prefix || '', autocomplete: 'off'})),
        field('Line', h('input', {name: 'line', value: p.line || '', size: 6})),
        field('Station', h('input', {name: 'station', value: p.station || '', size: 10})),
        field('Test', h('input', {name: 'test', value: p.test || '', size: 6})),
        field('Verdict', select('verdict', ['', 'pass', 'fail', 'invalid'], p.verdict || '')),
        field(
            'From',
            h('input', {type: 'datetime-local', name: 'from', value: localFromIso(p.from)})),
        field('To', h('input', {type: 'datetime-local', name: 'to', value: localFromIso(p.to)})),
        field('Profile', h('input', {name: 'profile', value: p.profile || '', size: 12})),
        field('Version', h('input', {
                name: 'profile_version',
                value: p.profile_version || '',
                size: 4,
                inputmode: 'numeric'
              })),
        h('button', {type: 'submit', class: 'primary'}, 'Search'));
    form.addEventListener('submit', (ev) => {
      ev.preventDefault();
      const f = new FormData(form);
      go('/units', {
        serial_prefix: f.get('serial_prefix').trim(),
        line: f.get('line').trim(),
        station: f.get('station').trim(),
        test: f.get('test').trim(),
        verdict: f.get('verdict'),
        from: isoFromLocal(f.get('from')),
        to: isoFromLocal(f.get('to')),
        profile: f.get('profile').trim(),
        profile_version: f.get('profile_version').trim(),
      });
    });
    const out = h('div', {}, h('p', {class: 'muted'}, 'Searching…'));
    page('Units', form, pickedBar(), out);
    const query = {};
    for (const k
             of ['serial_prefix', 'line', 'station', 'test', 'verdict', 'from', 'to', 'profile',
                 'profile_version', 'cursor']) {
      if (p[k]) query[k] = p[k];
    }
    query.limit = 50;
    try {
      const data = await api('GET', '/api/v1/units' + qs(query));
      const rows = data.units.map(
          (u) =>
              [h('input', {
                 type: 'checkbox',
                 'aria-label': 'pick ' + u.serial + ' #' + u.id,
                 checked: picked.has(u.id),
                 onchange: (ev) => {
                   picked.toggle(u, ev.target.checked);
                   refreshPicked();
                 }
               }),
               h('a', {href: '#/unit/' + encodeURIComponent(u.serial)}, u.serial),
               localTime(u.measured_at), u.line, u.station, u.test,
               versionText(u.profile, u.profile_version), u.attempt > 1 ? 'retest ' + u.attempt : '1',
               verdictCell(u.verdict)]);
      const next = data.next_cursor ?
          h('a',
            {href: '#/units' + qs(Object.assign({}, p, {cursor: data.next_cursor})), class: 'next'},
            'Older →') :
          h('span', {class: 'muted'}, 'end of the list');
      fill(out,
          data.units.length ? table(
                                  [
                                    'Pick', 'Serial', 'Measured', 'Line', 'Station', 'Test',
                                    'Profile', 'Attempt', 'Verdict'
                                  ],
                                  rows, {
                                    class: 'units',
                                    caption: 'newest first, ' + data.units.length + ' on this page'
                                  }) :
                              h('p', {}, 'No unit matches.'),
          h('div', {class: 'pager'},
            p.cursor ?
                h('a', {href: '#/units' + qs(Object.assign({}, p, {cursor: ''}))}, '← Newest') :
                null,
            next));
    } catch (e) {
      fill(out, errorBox(e, form));
    }
  });
  function field(label, input) {
    return h('label', {}, label, input);
  }
  function select(name, options, value) {
    return h('select', {name}, options.map((o) => {
      const [v, text] = Array.isArray(o) ? o : [o, o || 'any'];
      return h('option', {value: v, selected: v === value}, text);
    }));
  }
  let pickedEl = null;
  function pickedBar() {
    pickedEl = h('div', {class: 'panel no-print', id: 'picked'});
    refreshPicked();
    return pickedEl;
  }
  function refreshPicked() {
    if (!pickedEl) return;
    const list = picked.load();
    fill(pickedEl,
        h('strong', {}, list.length + ' picked'), ' ',
        list.length ?
            h('span', {class: 'muted'},
              list.slice(0, 8).map((x) => x.serial + (x.test ? ' (' + x.test + ')' : '')).join(', ') +
                  (list.length > 8 ? ', …' : '')) :
            h('span', {class: 'muted'},
              'tick units to compare, diagnose or fit them in the lab, or to teach a profile from them'),
        ' ', list.length && can('engineer') ? h('a', {href: '#/lab'}, 'Open in the lab') : null,
        ' ',
        list.length ? h('button', {
          type: 'button',
          onclick: () => {
            picked.clear();
            refreshPicked();
            navigate();
          }
        },
                        'Clear') :
                      null);
  }

  // ------------------------------------------------------------------------------------------
  // A unit

  route('/unit/(.+)', async (p, serial) => {
    page('Unit ' + serial, h('p', {class: 'muted'}, 'Loading…'));
    let unit;
    try {
      unit = await api('GET', '/api/v1/units/' + encodeURIComponent(serial));
    } catch (e) {
      page('Unit ' + serial, errorBox(e));
      return;
    }
    // The unit verdict over the test plan (the one definition the shift report uses too), then
    // each test: the plan's first, in plan order.
    const plan = (unit.unit && unit.unit.test_plan) || [];
    const tests = Object.entries(unit.tests || {}).sort(([a], [b]) => {
      const ia = plan.indexOf(a), ib = plan.indexOf(b);
      return (ia < 0 ? 99 : ia) - (ib < 0 ? 99 : ib) || a.localeCompare(b);
    });
    const summary = h(
        'div', {class: 'cards'},
        card(unit.verdict || 'incomplete',
             'unit verdict' + (plan.length ? ' (test plan: ' + plan.join(', then ') + ')' : '')),
        tests.map(
            ([test, t]) => t.last ?
                card(t.last.verdict,
                     test + ': ' + t.attempts + (t.attempts > 1 ? ' attempts' : ' attempt') +
                         (t.required === false ? ' (not in the plan)' : '')) :
                card('missing', test + ': required, no result yet')));
    const unitCauses = unit.probable_causes || [];
    const causesBox = unitCauses.length ?
        [h('h2', {}, 'Probable cause of the unit (all its tests together)'),
         causeTable(unitCauses)] :
        [];
    const history = table(
        ['#', 'Measured', 'Test', 'Station', 'Profile', 'Verdict'],
        unit.measurements.map(
            (m, i) =>
                [String(i + 1), localTime(m.measured_at), m.test, m.station,
                 versionText(m.profile, m.profile_version), verdictCell(m.verdict)]),
        {caption: 'every attempt, oldest first (retest history)'});
    const actions =
        h('p', {class: 'no-print'}, h('button', {type: 'button', onclick: () => print()}, 'Print'),
          ' ',
          can('engineer') ? h('button', {
            type: 'button',
            class: 'primary',
            id: 'open-in-lab',
            onclick: () => {
              for (const m of unit.measurements) picked.toggle(m, true);
              go('/lab');
            }
          },
                              'Open in the lab') :
                            null);
    const attempts = h('div', {});
    page(
        'Unit ' + serial, summary, ...causesBox, actions, h('h2', {}, 'Retest history'), history,
        h('h2', {}, 'Attempts'), attempts);
    // Newest first: the attempt a person looks for is the last one.
    for (const m of [...unit.measurements].reverse()) add(attempts, await attemptView(m));
  });
  function card(value, label) {
    return h(
        'div', {class: 'card'}, h('div', {class: 'value verdict-' + String(value).replace(/\s+/g, '-')}, value),
        h('div', {class: 'label'}, label));
  }
  async function attemptView(m) {
    const box =
        h('section', {class: 'attempt ' + m.verdict, 'aria-label': 'attempt ' + m.id},
          h('h3', {}, m.test + ' · ' + localTime(m.measured_at) + ' · ', verdictCell(m.verdict),
            ' · measurement #' + m.id));
    let detail;
    try {
      detail = await api('GET', '/api/v1/measurements/' + m.id);
    } catch (e) {
      add(box, errorBox(e));
      return box;
    }
    const r = detail.result || {};
    if (r.message) add(box, h('p', {}, r.message));
    const violations = r.violations || [];
    if (violations.length) {
      add(box,
          h('h4', {}, 'Violations'),
          h('ul', {class: 'violations'},
            violations.map((v) => h('li', {}, v.message || [v.kind, v.name].filter(Boolean).join(' ') || 'a band'))));
    } else if (m.verdict === 'pass') {
      add(box, h('p', {class: 'muted'}, 'Every band held.'));
    }
    const causes = r.probable_causes || [];
    if (causes.length) add(box, h('h4', {}, 'Probable cause (this test)'), causeTable(causes));
    const params = h('div', {class: 'parameters-box'});
    add(box, params);
    const charts =
        h('div', {class: 'envelope'},
          h('p', {class: 'muted'}, 'Drawing the trace against its band…'));
    add(box, charts);
    api('GET', '/api/v1/measurements/' + m.id + '/envelope')
        .then((env) => {
          fill(charts, ...envelopeCharts(env));
          fill(params, ...parameterTable(env.parameters || {}));
        })
        .catch((e) => fill(charts, errorBox(e)));
    return box;
  }
  // Probable causes, best first: what the cause is in the line's words, its fitted values.
  function causeTable(causes) {
    return table(
        ['Cause', 'Values', 'Explains'],
        causes.slice(0, 5).map(
            (c) =>
                [(c.physics ? c.physics + ': ' : '') + (c.effect || c.parameter || c.kind || '–'),
                 Object.entries(c.params || {})
                     .map(([k, v]) => k + ' = ' + fmt(v) + (c.units && c.units[k] ? ' ' + c.units[k] : ''))
                     .join(', '),
                 pct(c.explains !== undefined ? c.explains : c.explained)]),
        {numeric: [2], class: 'causes'});
  }
  // The parameters identified on the unit's own trace against their band (the envelope
  // answer carries each with its limits and whether it is inside).
  function parameterTable(params) {
    const names = Object.keys(params);
    if (!names.length) return [];
    return [
      h('h4', {}, 'Identified parameters'),
      table(['Parameter', 'Identified', 'Nominal', 'Lower', 'Upper', 'Inside', 'Std. error', 'Unit'],
            names.map((name) => {
              const q = params[name];
              return [
                name, fmt(q.value), fmt(q.nominal), fmt(q.lower), fmt(q.upper),
                q.inside === null || q.inside === undefined ?
                    (q.identifiable === false ? 'not identifiable' : '–') :
                    h('span', {class: q.inside ? 'verdict-pass' : 'verdict-fail'}, q.inside ? 'yes' : 'no'),
                fmt(q.std_error), q.unit || ''
              ];
            }),
            {numeric: [1, 2, 3, 4, 6], class: 'parameters'})
    ];
  }

  // The measured trace over the benchmark with the envelope shaded and the samples outside it
  // marked; the residual (measured - benchmark) under it with the allowed deviation.
  function envelopeCharts(env) {
    const out = [];
    for (const [name, c] of Object.entries(env.channels)) {
      const marked = c.measured.map(() => null);
      for (const k of c.outside || []) marked[k] = c.measured[k];
      const unit = c.unit || '';
      const hasBand = Array.isArray(c.lower) && Array.isArray(c.upper);
      const series =
          [{label: 't [s]'}, {label: 'benchmark', stroke: '#57606a', dash: [6, 4], width: 1.5}];
      const data = [env.t, c.bench];
      const bands = [];
      if (hasBand) {
        series.push(
            {label: 'upper', stroke: 'rgba(11,92,173,.35)', width: 1},
            {label: 'lower', stroke: 'rgba(11,92,173,.35)', width: 1});
        data.push(c.upper, c.lower);
        bands.push({series: [2, 3], fill: 'rgba(11,92,173,.14)'});
      }
      series.push({label: 'measured', stroke: '#1b1f24', width: 1.5});
      data.push(c.measured);
      series.push({
        label: 'outside the band (' + (c.outside || []).length + ')',
        stroke: '#c21d1d',
        paths: noLine,
        points: {show: true, size: 7, fill: '#c21d1d', stroke: '#c21d1d'}
      });
      data.push(marked);
      const fig = chart(
          name + ' [' + unit + '] — measured against the benchmark' +
              (hasBand ? ' and its envelope' : ''),
          {
            series,
            bands,
            scales: {x: {time: false}},
            axes: [{label: 't [s]'}, {label: name + ' [' + unit + ']', size: 70}],
          },
          data, 250);
      fig.classList.add('trace-chart');
      fig.dataset.channel = name;
      fig.dataset.outside = String((c.outside || []).length);
      out.push(fig);
      const rseries = [{label: 't [s]'}, {label: 'residual', stroke: '#8250df', width: 1.2}];
      const rdata = [env.t, c.residual];
      if (hasBand) {
        rseries.push(
            {label: '+allowed', stroke: 'rgba(11,92,173,.6)', dash: [4, 3]},
            {label: '−allowed', stroke: 'rgba(11,92,173,.6)', dash: [4, 3]});
        rdata.push(c.upper.map((u, k) => u - c.bench[k]), c.lower.map((l, k) => l - c.bench[k]));
      }
      const rfig = chart(
          'residual ' + name + ' = measured − benchmark [' + unit + ']', {
            series: rseries,
            scales: {x: {time: false}},
            axes: [{label: 't [s]'}, {size: 70}],
          },
          rdata, 150);
      rfig.classList.add('residual-chart');
      out.push(rfig);
    }
    return out;
  }

  // ------------------------------------------------------------------------------------------
  // Shift report

  route('/shift', async (p) => {
    const form =
        h('form', {class: 'filters', 'aria-label': 'Choose a shift'},
          field('Date', h('input', {type: 'date', name: 'date', value: p.date || ''})),
          field('Shift', h('input', {name: 'shift', value: p.shift || '', size: 4})),
          field('Line', h('input', {name: 'line', value: p.line || '', size: 6})),
          h('button', {type: 'submit', class: 'primary'}, 'Show'));
    form.addEventListener('submit', (ev) => {
      ev.preventDefault();
      const f = new FormData(form);
      go('/shift', {date: f.get('date'), shift: f.get('shift').trim(), line: f.get('line').trim()});
    });
    const out = h('div', {}, h('p', {class: 'muted'}, 'Loading…'));
    page('Shift report', form, out);
    const q = {date: p.date, shift: p.shift, line: p.line};
    let r;
    try {
      r = await api('GET', '/api/v1/reports/shift' + qs(q));
    } catch (e) {
      fill(out, errorBox(e, form));
      return;
    }
    const which = {date: r.date, shift: r.shift, line: r.line || ''};
    const nav = h(
        'p', {class: 'no-print'},
        r.previous ? h('a', {
          href: '#/shift' + qs({date: r.previous.date, shift: r.previous.shift, line: r.line || ''})
        },
                       '← ' + r.previous.date + ' ' + r.previous.shift) :
                     null,
        ' · ',
        r.next ?
            h('a',
              {href: '#/shift' + qs({date: r.next.date, shift: r.next.shift, line: r.line || ''})},
              r.next.date + ' ' + r.next.shift + ' →') :
            null,
        ' · ',
        h('a', {href: '/reports/shift' + qs(which), target: '_blank', rel: 'noopener'},
          'Printable page'),
        ' · ', h('a', {href: '/api/v1/reports/shift.csv' + qs(which), download: ''}, 'CSV'), ' · ',
        h('a', {href: '/api/v1/reports/shift.dfq' + qs(which), download: ''}, 'Q-DAS DFQ'));
    const head =
        h('p', {},
          'Shift ' + r.shift + ' of ' + r.date + ' (' + r.shift_start + '–' + r.shift_end + ', ' +
              r.time_zone + ')' + (r.line ? ', line ' + r.line : ', all lines') +
              (r.complete ? '' : ' — still running'));
    const cards =
        h('div', {class: 'cards'}, numberCard(r.tested, 'units tested'),
          numberCard(r.passed, 'passed'), numberCard(r.failed, 'failed'),
          numberCard(r.invalid, 'invalid'), numberCard(r.incomplete || 0, 'incomplete'),
          numberCard(pct(r.first_pass_yield), 'first-pass yield'),
          numberCard(pct(r.final_yield), 'final yield'),
          numberCard(r.retests ? r.retests.serials : 0, 'units retested'));
    const hours = r.hourly || [];
    const hourly =
        chart(
            'results per hour', {
              series: [
                {label: 'hour'},
                // Stacked: the running sums, the tallest drawn first so each lower part is
                // drawn over it (see stacked()).
                {
                  label: 'invalid (on top)',
                  fill: 'rgba(138,90,0,.7)',
                  stroke: '#8a5a00',
                  paths: bars
                },
                {label: 'fail', fill: 'rgba(194,29,29,.8)', stroke: '#c21d1d', paths: bars},
                {label: 'pass', fill: 'rgba(26,127,55,.85)', stroke: '#1a7f37', paths: bars}
              ],
              scales: {
                x: {time: false, range: [-0.6, Math.max(0, hours.length - 1) + 0.6]},
                y: {range: [0, Math.max(1, ...stacked(hours)[1]) * 1.1]}
              },
              axes:
                  [
                    {
                      values: (u, ticks) =>
                          ticks
                              .map((t) => (Number.isInteger(t) && hours[t] ? hours[t].label || '' : '')),
                      splits: () => hours.map((_, i) => i)
                    },
                    {label: 'results'}
                  ],
            },
            stacked(hours), 240);
    hourly.classList.add('hourly-chart');
    const causes = (r.probable_causes && r.probable_causes.causes) || [];
    const pareto = causes.length ?
        paretoChart(
            'failed units by probable cause (Pareto)',
            causes.map((c) => (c.physics ? c.physics + ' (' + c.cause + ')' : c.cause)),
            causes.map((c) => c.units)) :
        h('p', {class: 'muted'}, 'No failed unit in this shift.');
    pareto.classList && pareto.classList.add('pareto-cause');
    const reasons = r.failure_reasons || [];
    const byBand = reasons.length ?
        paretoChart(
            'failed units by band (Pareto)',
            reasons.map((x) => [x.kind, x.name].filter(Boolean).join(' ')), reasons.map((x) => x.units)) :
        null;
    const breakdown = (rows, key) => table(
        [key, 'Units', 'Passed', 'Failed', 'Invalid', 'Incomplete', 'First-pass yield',
         'Final yield'],
        rows.map(
            (x) =>
                [x[key.toLowerCase()], count(x.tested), count(x.passed), count(x.failed),
                 count(x.invalid), count(x.incomplete), pct(x.first_pass_yield),
                 pct(x.final_yield)]),
        {numeric: [1, 2, 3, 4, 5, 6, 7]});
    const notPassed = table(
        ['Serial', 'Last result', 'Line', 'Station', 'Test', 'Verdict', 'Why'],
        (r.not_passed || [])
            .map(
                (u) =>
                    [h('a', {href: '#/unit/' + encodeURIComponent(u.serial)}, u.serial),
                     localTime(u.at), u.line, u.station, u.test, verdictCell(u.verdict),
                     u.message || '']),
        {class: 'not-passed'});
    fill(out,
        nav, head, cards, hourly,
        h('div', {class: 'grid2'}, h('div', {}, pareto), h('div', {}, byBand)),
        h('h2', {}, 'Units that did not pass'),
        (r.not_passed || []).length ? notPassed : h('p', {}, 'Every unit passed.'),
        h('h2', {}, 'By line'), breakdown(r.lines || [], 'Line'), h('h2', {}, 'By station'),
        breakdown(r.stations || [], 'Station'), h('h2', {}, 'By test'),
        breakdown(r.tests || [], 'Test'),
        (r.notes || []).length ? h('ul', {class: 'muted'}, r.notes.map((n) => h('li', {}, n))) :
                                 null);
  });
  function numberCard(v, label) {
    return h(
        'div', {class: 'card'}, h('div', {class: 'value'}, typeof v === 'number' ? count(v) : orDash(v)),
        h('div', {class: 'label'}, label));
  }
  // Stacked bar columns (pass at the bottom): uPlot draws each bar from 0, so the columns are
  // the running sums all, pass + fail, pass, drawn in that order, each over the taller one.


  function stacked(hours) {
    const x = hours.map((_, i) => i);
    const n = (v) => (typeof v === 'number' && Number.isFinite(v) ? v : 0);
    const v = (q) => q.results_by_verdict || {};
    const pass = hours.map((q) => n(v(q).pass));
    const fail = hours.map((q) => n(v(q).pass) + n(v(q).fail));
    const all = hours.map((q) => n(v(q).pass) + n(v(q).fail) + n(v(q).invalid));
    return [x, all, fail, pass];
  }

  // Categories sorted by count as horizontal bars (SVG): each category's name on its own row at
  // the left (shortened to the room there, the whole name as its tooltip and in the table under
  // the chart), its count and the cumulative share at the bar's end. Names as long as
  // "envelope theta_sw" never run into each other, whatever the number of categories.
  function paretoChart(title, labels, counts) {
    counts = counts.map((v) => (typeof v === 'number' && Number.isFinite(v) ? v : 0));
    const order = counts.map((c, i) => i).sort((a, b) => counts[b] - counts[a]);
    const l = order.map((i) => (labels[i] === null || labels[i] === undefined || labels[i] === '' ?
                                    '–' :
                                    String(labels[i])));
    const c = order.map((i) => counts[i]);
    const total = c.reduce((a, b) => a + b, 0) || 1;
    let run = 0;
    const cum = c.map((v) => {
      run += v;
      return 100 * run / total;
    });
    const fig = h(
        'figure', {class: 'chart pareto', role: 'group', 'aria-label': title},
        h('figcaption', {}, title));
    const summary = title + ': ' +
        l.map((name, i) => name + ' ' + c[i] + ' (' + cum[i].toFixed(0) + ' % cumulative)')
            .join(', ');
    // Drawn once the figure is in the page: the bars take its width, the names are measured.
    requestAnimationFrame(() => {
      const row = 26, top = 4, width = Math.max(320, (fig.clientWidth || 600) - 4);
      const labelWidth = Math.min(240, Math.round(width * 0.38));
      const barLeft = labelWidth + 10, barRight = width - 110;
      const max = Math.max(1, ...c);
      const svg = svgEl(
          'svg', {
            width, height: top + row * l.length + 4, viewBox: '0 0 ' + width + ' ' +
                (top + row * l.length + 4),
            role: 'img', 'aria-label': summary, class: 'pareto-svg'
          });
      fig.insertBefore(svg, fig.children[1] || null);
      l.forEach((name, i) => {
        const y = top + i * row;
        const w = Math.max(2, (barRight - barLeft) * c[i] / max);
        const label = svgEl(
            'text', {x: labelWidth, y: y + row / 2, 'text-anchor': 'end', 'dominant-baseline':
                         'central', class: 'pareto-label'});
        label.textContent = name;
        svg.append(label);
        fitText(label, name, labelWidth);
        svg.append(svgEl('rect', {
          x: barLeft, y: y + 4, width: w, height: row - 8, class: 'pareto-bar'
        }));
        const value = svgEl('text', {
          x: barLeft + w + 6, y: y + row / 2, 'dominant-baseline': 'central', class: 'pareto-value'
        });
        value.textContent = c[i] + ' · ' + cum[i].toFixed(0) + ' %';
        svg.append(value);
      });
      fig.dataset.series = '1';
      fig.dataset.points = String(l.length);
      fig.dataset.drawn = '1';
    });
    add(fig, h('p', {class: 'legend-note'}, 'at the end of each bar: failed units · cumulative share'),
        table(
        ['Category', 'Failed units', 'Cumulative'],
        l.map((name, i) => [name, String(c[i]), cum[i].toFixed(0) + ' %']), {numeric: [1, 2]}));
    return fig;
  }
  function svgEl(tag, attrs) {
    const el = document.createElementNS('http://www.w3.org/2000/svg', tag);
    for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, String(v));
    return el;
  }
  // Shortens an SVG text to `room` px with an ellipsis; the whole text becomes its tooltip.
  function fitText(el, text, room) {
    if (el.getComputedTextLength() <= room) return;
    let n = text.length;
    while (n > 1) {
      el.textContent = text.slice(0, --n) + '…';
      if (el.getComputedTextLength() <= room) break;
    }
    const tip = svgEl('title', {});
    tip.textContent = text;
    el.append(tip);
  }

  // ------------------------------------------------------------------------------------------
  // SPC

  // The SPC page: a chart of one metric of one station in one test (docs/spc.md). Its controls
  // only offer what the period's results carry (GET /api/v1/spc/metrics): a station's tests,
  // that test's metrics; a choice the period does not have falls back to the default, said so.
  const SPC_MAX_DAYS = 92;
  function spcPeriodProblem(from, to) {
    const f = from ? Date.parse(from) : NaN, t = to ? Date.parse(to) : Date.now();
    if (from && Number.isNaN(f)) return 'From is not a date and time: set From again.';
    if (to && Number.isNaN(t)) return 'To is not a date and time: set To again.';
    const f2 = from ? f : t - 7 * 86400e3;
    if (!(f2 < t)) return 'From must be before To' + (to ? '' : ' (now, when To is empty)') + ': change From or To.';
    if (t - f2 > SPC_MAX_DAYS * 86400e3)
      return 'A chart spans at most ' + SPC_MAX_DAYS + ' days: move From and To closer together.';
    return null;
  }
  route('/spc', async (p) => {
    const now = new Date();
    const from = p.from || new Date(now.getTime() - 7 * 86400e3).toISOString();
    const to = p.to || '';
    const notes = [];
    let catalog = null, catalogError = null;
    const periodProblem = spcPeriodProblem(from, to);
    if (!periodProblem) {
      try {
        catalog = await api('GET', '/api/v1/spc/metrics' + qs({from, to}));
      } catch (e) {
        catalogError = e;
      }
    }
    const stations = (catalog && catalog.stations) || [];
    const testsOf = (st) => (st ? st.tests.filter((t) => (t.metrics || []).length) : []);
    let st = stations.find((x) => x.station === p.station);
    if (p.station && !st && stations.length)
      notes.push('Station ' + p.station + ' has no result with metrics in this period: showing ' +
                 stations[0].station + '.');
    st = st || stations.find((x) => testsOf(x).length) || stations[0];
    const defaultTest = (x) => {
      const tests = testsOf(x);
      return tests.find((t) => t.test === (x && x.default_test)) || tests[0];
    };
    let test = testsOf(st).find((t) => t.test === p.test);
    if (p.test && !test && testsOf(st).length)
      notes.push('Station ' + st.station + ' ran no test ' + p.test +
                 ' with metrics in this period: showing ' + defaultTest(st).test + '.');
    const testChosen = Boolean(test);
    test = test || defaultTest(st);
    const defaultMetric = (t) => {
      const m = (t && t.metrics) || [];
      return m.includes('rms.T_tb') ? 'rms.T_tb' : (m[0] || '');
    };
    let metric = test && test.metrics.includes(p.metric) ? p.metric : '';
    if (p.metric && !metric && test)
      notes.push('Test ' + test.test + ' at ' + st.station + ' has no ' + p.metric +
                 ' in this period: showing ' + defaultMetric(test) + '.');
    metric = metric || defaultMetric(test);

    // The controls: choosing a station offers its tests, choosing a test its metrics.
    const stationSelect =
        select('station', stations.map((x) => [x.station, x.station]), st ? st.station : '');
    const testSelect = select('test', [], '');
    const metricSelect = select('metric', [], '');
    const fillTests = (x, value) => {
      fill(testSelect, ...testsOf(x).map(
          (t) => h('option', {value: t.test, selected: t.test === value},
                   t.test + (x.default_test === t.test ? ' (first of the plan)' : ''))));
    };
    const fillMetrics = (t, value) => {
      const m = (t && t.metrics) || [];
      fill(metricSelect,
          ...m.map((name) => h('option', {value: name, selected: name === value}, name)));
    };
    fillTests(st, test ? test.test : '');
    fillMetrics(test, metric);
    stationSelect.addEventListener('change', () => {
      const x = stations.find((y) => y.station === stationSelect.value);
      const t = defaultTest(x);
      fillTests(x, t ? t.test : '');
      fillMetrics(t, defaultMetric(t));
    });
    testSelect.addEventListener('change', () => {
      const x = stations.find((y) => y.station === stationSelect.value);
      const t = testsOf(x).find((y) => y.test === testSelect.value);
      fillMetrics(t, t && t.metrics.includes(metricSelect.value) ? metricSelect.value : defaultMetric(t));
    });
    const nothing = !stations.length;
    for (const el of [stationSelect, testSelect, metricSelect]) el.disabled = nothing;
    const problem = h('div', {class: 'form-problem'});
    const form = h(
        'form', {class: 'filters', 'aria-label': 'Choose a chart'},
        field('Station', stationSelect), field('Test', testSelect), field('Metric', metricSelect),
        field(
            'From', h('input', {type: 'datetime-local', name: 'from', value: localFromIso(from)})),
        field('To', h('input', {type: 'datetime-local', name: 'to', value: localFromIso(to)})),
        h('button', {type: 'submit', class: 'primary'}, 'Chart'));
    form.addEventListener('submit', (ev) => {
      ev.preventDefault();
      const f = new FormData(form);
      const next = {
        station: f.get('station') || '',
        test: f.get('test') || '',
        metric: f.get('metric') || '',
        from: isoFromLocal(f.get('from')),
        to: isoFromLocal(f.get('to'))
      };
      const bad = spcPeriodProblem(next.from, next.to);
      if (bad) {
        fill(problem, h('p', {class: 'error', role: 'alert'}, bad));
        return;
      }
      go('/spc', next);
    });
    const out = h('div', {});
    page('SPC', form, problem, out);
    if (periodProblem) {
      fill(problem, h('p', {class: 'error', role: 'alert'}, periodProblem));
      return;
    }
    if (catalogError) {
      add(out, errorBox(catalogError, form));
      return;
    }
    for (const n of notes) add(out, h('p', {class: 'muted note'}, n));
    if (!st || !test || !metric) {
      add(out, h('p', {}, 'No result with metrics in this period: choose a longer period (From, To).'));
      return;
    }
    let s;
    try {
      // Without a test chosen, the daemon takes the first of the station's test plan and says so.
      s = await api('GET', '/api/v1/spc' +
                               qs({station: st.station, test: testChosen ? test.test : '', metric, from, to}));
    } catch (e) {
      add(out, errorBox(e, form));
      return;
    }
    if (s.test && s.test !== testSelect.value) fillTests(st, s.test);
    if (s.test_default && s.test_default_reason)
      add(out, h('p', {class: 'muted test-default'},
                 s.test_default_reason.charAt(0).toUpperCase() + s.test_default_reason.slice(1) +
                     '. Choose another under Test.'));
    add(out, ...spcView(s));
  });
  // The I-MR chart of GET /api/v1/spc (docs/spc.md): individuals with CL and the 3-sigma
  // limits, the points that complete a broken rule marked; the moving range with its UCL;
  // capability against the band's limits.
  // Ticks of a count axis: whole numbers only (a unit 1.5 is no unit).
  const WHOLE = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000];
  function spcView(s) {
    const pts = s.points || [];
    const x = pts.map((_, i) => i + 1);
    const vals = pts.map((q) => q.value);
    const ind = (s.chart && s.chart.individuals) || {};
    const mrc = (s.chart && s.chart.moving_range) || {};
    const flat = (v) => pts.map(() => (v === null || v === undefined ? null : v));
    const flagged = pts.map((q) => ((q.flags || []).length ? q.value : null));
    const unit = s.unit ? ' [' + s.unit + ']' : '';
    const out = [];
    if (!pts.length) {
      return [h('p', {}, 'No value of ' + s.metric + ' at ' + s.station + ' in this period' +
                             (s.reason ? ': ' + s.reason : '.'))];
    }
    const ichart = chart(
        'individuals: ' + s.metric + unit + ' at ' + s.station + (s.test ? ', test ' + s.test : ''), {
          series: [
            {label: 'n'}, {label: 'value', stroke: '#1b1f24', points: {show: true, size: 4}},
            {label: 'CL', stroke: '#1a7f37'}, {label: 'UCL', stroke: '#c21d1d', dash: [6, 4]},
            {label: 'LCL', stroke: '#c21d1d', dash: [6, 4]}, {
              label: 'rule broken',
              stroke: '#c21d1d',
              paths: noLine,
              points: {show: true, size: 9, fill: '#c21d1d'}
            }
          ],
          scales: {x: {time: false}},
          axes: [{label: 'unit (in time order)', incrs: WHOLE}, {size: 70}],
        },
        [x, vals, flat(ind.centre), flat(ind.ucl), flat(ind.lcl), flagged], 260);
    ichart.classList.add('spc-i');
    ichart.dataset.flagged = String(flagged.filter((v) => v !== null).length);
    out.push(ichart);
    const mr = pts.map((q) => (q.moving_range === undefined ? null : q.moving_range));
    out.push(chart(
        'moving range (span 2)' + unit, {
          series: [
            {label: 'n'}, {label: 'MR', stroke: '#8250df', points: {show: true, size: 3}},
            {label: 'MR-bar', stroke: '#1a7f37'}, {label: 'UCL', stroke: '#c21d1d', dash: [6, 4]}
          ],
          scales: {x: {time: false}},
          axes: [{incrs: WHOLE}, {size: 70}],
        },
        [x, mr, flat(mrc.centre), flat(mrc.ucl)], 170));
    const cap = s.capability || {};
    const capTable = table(
        ['', 'Value'],
        [
          ['n', count(s.n)], ['LSL', fmt(cap.lsl)], ['USL', fmt(cap.usl)],
          ['mean', fmt(cap.mean)], ['σ within (MR-bar/d2)', fmt(cap.sigma_within)],
          ['σ overall', fmt(cap.sigma_overall)], ['Cp', fmt(cap.cp, 3)], ['Cpk', fmt(cap.cpk, 3)],
          ['Pp', fmt(cap.pp, 3)], ['Ppk', fmt(cap.ppk, 3)]
        ],
        {numeric: [1], class: 'capability'});
    const notes = Object.entries(cap.reasons || {}).map(([k, v]) => k + ': ' + v);
    if (s.spec && s.spec.source) notes.push('limits from ' + s.spec.source + (s.spec.limits_changed ? ' (the limits changed in this period)' : ''));
    if (s.truncated) notes.push('only the newest ' + s.limit + ' of ' + s.matched + ' values');
    const skipped = s.skipped || {};
    if (skipped.invalid || skipped.not_identifiable) notes.push('skipped: ' + (skipped.invalid || 0) + ' invalid, ' + (skipped.not_identifiable || 0) + ' not identifiable');
    const rules = (s.violations || []).map(
        (v) => h('li', {class: 'flagged'},
                 v.rule + ' ' + (v.name || '') + ': points ' +
                     (v.points || []).map((i) => i + 1).slice(0, 20).join(', ') +
                     ((v.points || []).length > 20 ? ', …' : '')));
    out.push(h('div', {class: 'grid2'},
        h('div', {}, h('h2', {}, 'Capability'), capTable,
          notes.map((n) => h('p', {class: 'muted'}, n))),
        h('div', {}, h('h2', {}, 'Rules broken (' + (s.rule_set || '') + ')'),
          rules.length ? h('ul', {class: 'rules'}, rules) :
                         h('p', {}, s.rules_evaluated === false ? (s.rules_reason || 'the rules were not evaluated') : 'None: the process looks in control.'),
          h('p', {class: 'muted'}, 'The rules and the formulas: docs/spc.md.'))));
    return out;
  }


  // ------------------------------------------------------------------------------------------
  // Profiles

  route('/profiles', async () => {
    const data = await api('GET', '/api/v1/profiles');
    page(
        'Profiles',
        table(
            ['Profile', 'Versions', 'Active', 'Created'],
            data.profiles.map(
                (x) =>
                    [h('a', {href: '#/profiles/' + encodeURIComponent(x.name)}, x.name),
                     count(x.latest_version), x.active_version ? 'v' + x.active_version : 'none',
                     localTime(x.created_at)]),
            {numeric: [1]}));
  });
  route('/profiles/([^/]+)', async (p, name) => {
    const [prof, audit] = await Promise.all([
      api('GET', '/api/v1/profiles/' + encodeURIComponent(name)),
      api('GET', '/api/v1/profiles/' + encodeURIComponent(name) + '/audit')
    ]);
    const versions = prof.versions || [];
    const rows = versions.map(
        (v) =>
            ['v' + v.version, v.author, localTime(v.created_at), v.comment || '',
             v.active ? h('strong', {}, 'active') : '',
             can('engineer') && !v.active ? h('button', {
               type: 'button',
               class: 'activate',
               onclick: () => activateDialog(name, v.version)
             },
                                              'Activate…') :
                                            '',
             can('engineer') ? h('button', {
               type: 'button',
               class: 'reevaluate',
               onclick: () => reevaluate(name, v.version)
             },
                                 'Re-evaluate') :
                               '']);
    const last = versions.length ? versions[versions.length - 1].version : 1;
    const diffForm =
        h('form', {class: 'filters', 'aria-label': 'Compare versions'},
          field('From', h('input', {
                  name: 'from',
                  value: p.from || Math.max(1, last - 1),
                  size: 4,
                  inputmode: 'numeric'
                })),
          field('To', h('input', {name: 'to', value: p.to || last, size: 4, inputmode: 'numeric'})),
          h('button', {type: 'submit'}, 'Compare'));
    const diffOut = h('div', {class: 'diff-out'});
    diffForm.addEventListener('submit', (ev) => {
      ev.preventDefault();
      const f = new FormData(diffForm);
      showDiff(name, f.get('from'), f.get('to'), diffOut);
    });
    const jobOut = h('div', {id: 'job-out'});
    page(
        'Profile ' + name,
        table(['Version', 'Who', 'When', 'Why', 'Active', '', ''], rows, {class: 'versions'}),
        jobOut, h('h2', {}, 'What changed between two versions'), diffForm, diffOut,
        can('engineer') ? teachInPanel(name) : null,
        h('h2', {}, 'Model history: the error against the version'), historyChart(name, versions),
        h('h2', {}, 'Audit log'),
        table(
            ['When', 'Who', 'What', 'Details'],
            (audit.entries || audit.audit || [])
                .slice()
                .reverse()
                .map((a) => [localTime(a.at), a.actor, a.action, detailsText(a.details)]),
            {class: 'audit'}));
    if (versions.length > 1) showDiff(name, p.from || last - 1, p.to || last, diffOut);
  });
  async function showDiff(name, from, to, out) {
    try {
      const d = await api(
          'GET', '/api/v1/profiles/' + encodeURIComponent(name) + '/diff' + qs({from, to}));
      const rows = (d.changes || [])
                       .map(
                           (c) =>
                               [c.path, h('span', {class: 'from'}, short(c.from)),
                                h('span', {class: 'to'}, short(c.to))]);
      fill(out,
          rows.length ? table(['Path', 'v' + from, 'v' + to], rows, {class: 'diff'}) :
                        h('p', {}, 'v' + from + ' and v' + to + ' are the same.'));
    } catch (e) {
      fill(out, errorBox(e));
    }
  }
  function short(v) {
    if (v === null || v === undefined) return '(absent)';
    const s = typeof v === 'string' ? v : JSON.stringify(v);
    return s.length > 300 ? s.slice(0, 299) + '…' : s;
  }
  function activateDialog(name, version) {
    const reason = h('textarea', {
      name: 'reason',
      rows: 3,
      cols: 40,
      required: true,
      maxlength: 1000,
      'aria-label': 'reason'
    });
    const dlg =
        h('dialog', {'aria-label': 'Activate version ' + version},
          h('form', {method: 'dialog'}, h('h2', {}, 'Activate ' + name + ' v' + version + '?'),
            h('p', {},
              'From the next submission on, every unit of this profile is checked against v' +
                  version + '. The reason goes into the audit log.'),
            field('Reason', reason),
            h('p', {},
              h('button', {value: 'cancel', type: 'submit', formnovalidate: true}, 'Cancel'), ' ',
              h('button', {value: 'ok', type: 'submit', class: 'danger', id: 'confirm-activate'},
                'Activate v' + version))));
    document.body.append(dlg);
    dlg.addEventListener('close', async () => {
      const ok = dlg.returnValue === 'ok';
      const why = reason.value.trim();
      dlg.remove();
      if (!ok) return;
      if (!why) {
        toast('an activation needs a reason', true);
        return;
      }
      try {
        await api(
            'POST', '/api/v1/profiles/' + encodeURIComponent(name) + '/activate',
            {version, reason: why});
        toast(name + ' v' + version + ' is active');
        navigate();
      } catch (e) {
        toast(e.message, true);
      }
    });
    dlg.showModal();
    reason.focus();
  }
  async function reevaluate(name, version) {
    const out = document.getElementById('job-out');
    try {
      const job = await api(
          'POST', '/api/v1/profiles/' + encodeURIComponent(name) + '/reevaluate', {version});
      fill(out, h('h2', {}, 'Re-evaluation of the stored units against v' + version));
      await followJob(job.id, out, (res) => reevaluationView(res));
    } catch (e) {
      fill(out, errorBox(e));
    }
  }
  function reevaluationView(r) {
    const changed = r.changed || [];
    return [
      h('p', {},
        count(r.measurements) + ' measurements: stored ' + countText(r.stored) + '; with v' + r.draft +
            ' ' + countText(r.with_draft) + '.'),
      changed.length ?
          table(
              ['Measurement', 'Serial', 'Stored', 'With the draft', 'First violation'],
              changed.map(
                  (c) =>
                      ['#' + c.id,
                       h('a', {href: '#/unit/' + encodeURIComponent(c.serial)}, c.serial),
                       verdictCell(c.stored), verdictCell(c.draft), c.first_violation || '']),
              {class: 'changed'}) :
          h('p', {}, 'No verdict would change.')
    ];
  }
  function countText(c) {
    return c ? count(c.pass) + ' pass, ' + count(c.fail) + ' fail, ' + count(c.invalid) + ' invalid' : '–';
  }
  function teachInPanel(name) {
    const list = picked.load().filter((x) => x.profile === name);
    const tests = [...new Set(list.map((x) => x.test))];
    const out = h('div', {});
    const form =
        h('form', {class: 'filters', 'aria-label': 'Teach in'},
          field('Test', select('test', tests.map((t) => [t, t]), tests[0] || '')),
          field('k (σ)', h('input', {name: 'k', value: '4', size: 3, inputmode: 'decimal'})),
          field('Comment', h('input', {name: 'comment', size: 30})),
          h('button', {type: 'submit', disabled: list.length < 5},
            'Teach in from ' + list.length + ' picked units'));
    form.addEventListener('submit', async (ev) => {
      ev.preventDefault();
      const f = new FormData(form);
      const test = f.get('test');
      const ids = list.filter((x) => x.test === test).map((x) => x.id);
      try {
        const body = {test, measurement_ids: ids, k: Number(f.get('k'))};
        if (f.get('comment').trim()) body.comment = f.get('comment').trim();
        const r =
            await api('POST', '/api/v1/profiles/' + encodeURIComponent(name) + '/teach-in', body);
        fill(out,
            h('p', {},
              'Stored as v' + count(r.version) + ' (from v' + count(r.based_on) + ', ' + count(r.units) +
                  ' units, not active). Re-evaluate it before activating.'),
            table(
                ['Band item', 'Mean', 'σ', 'Lower', 'Upper', 'Unit'],
                (r.teach_in.limits || [])
                    .map(
                        (l) =>
                            [l.item, fmt(l.mean), fmt(l.sigma), fmt(l.lower), fmt(l.upper),
                             l.unit || '']),
                {numeric: [1, 2, 3, 4]}));
      } catch (e) {
        fill(out, errorBox(e, form));
      }
    });
    return h(
        'section', {}, h('h2', {}, 'Teach-in from picked units'),
        list.length ? null :
                      h('p', {class: 'muted'},
                        'Pick at least 5 known-good units of this profile on the Units page.'),
        form, out);
  }
  // The model history of the newest version: residual RMS / noise per test and channel
  // against the version (1 = down to the noise).
  function historyChart(name, versions) {
    const box = h('div', {class: 'history'}, h('p', {class: 'muted'}, 'Loading…'));
    if (!versions.length) {
      fill(box, h('p', {}, 'No version.'));
      return box;
    }
    const last = versions[versions.length - 1].version;
    api('GET', '/api/v1/profiles/' + encodeURIComponent(name) + '/versions/' + last)
        .then((doc) => {
          const hist = doc.history || (doc.document && doc.document.history) || [];
          if (!hist.length) {
            fill(box,
                h('p', {},
                  'No model change applied from the lab yet (the document has no history).'));
            return;
          }
          const keys = [];
          for (const e of hist)
            for (const [test, chans] of Object.entries(e.error || {}))
              for (const ch of Object.keys(chans))
                if (!keys.includes(test + '.' + ch)) keys.push(test + '.' + ch);
          const x = hist.map((e) => e.version);
          const series = [{label: 'version'}];
          const data = [x];
          keys.forEach((k, i) => {
            const [test, ch] = k.split('.');
            series.push({
              label: k,
              stroke: COLORS[i % COLORS.length],
              width: 2,
              points: {show: true, size: 6}
            });
            data.push(hist.map((e) => {
              const err = e.error && e.error[test] ? e.error[test][ch] : null;
              const noise = e.noise && e.noise[ch];
              return err === null || err === undefined ? null : (noise ? err / noise : err);
            }));
          });
          series.push({label: 'noise', stroke: '#57606a', dash: [5, 4]});
          data.push(x.map(() => 1));
          const fig = chart(
              'residual RMS / noise against the model version', {
                series,
                // Log scale: the error of a missing effect is often 100x the noise, and the
                // point is to see it come down to 1.
                scales: {x: {time: false, range: [x[0] - 0.3, x[x.length - 1] + 0.3]}, y: {distr: 3}},
                axes: [
                  {label: 'version', splits: () => x, values: (u, ticks) => ticks.map((t) => 'v' + t)},
                  {label: 'residual / noise (log)'}
                ]
              },
              data, 260);
          fig.classList.add('history-chart');
          fig.dataset.errors = JSON.stringify(data.slice(1, -1));
          fill(box,
              fig,
              table(
                  ['Version', 'Change', 'Date'],
                  hist.map((e) => ['v' + e.version, e.change || '', e.date || '']),
                  {class: 'history-table'}));
        })
        .catch((e) => fill(box, errorBox(e)));
    return box;
  }

  // ------------------------------------------------------------------------------------------
  // Lab

  route('/lab', async () => {
    if (!can('engineer')) {
      page('Lab', h('p', {}, 'The lab needs the engineer role.'));
      return;
    }
    const list = picked.load();
    const profiles = [...new Set(list.map((x) => x.profile))];
    const kind = select(
        'kind',
        [
          ['diagnose', 'diagnose: which effect is missing'],
          ['compare', 'compare: model against measurement'], ['fit', 'fit: parameters']
        ],
        'diagnose');
    const free = h('input', {name: 'free', size: 30, placeholder: 'lugre_worm.F_C, h_pg'});
    const form =
        h('form', {class: 'filters', 'aria-label': 'Start a lab job'}, field('Job', kind),
          field('Free parameters (fit)', free), field('Deadline [s]', h('input', {
                                                        name: 'deadline',
                                                        size: 4,
                                                        value: '',
                                                        inputmode: 'numeric',
                                                        placeholder: 'default'
                                                      })),
          h('button', {
            type: 'submit',
            class: 'primary',
            id: 'start-job',
            disabled: !list.length || profiles.length !== 1
          },
            'Start'));
    const out = h('div', {id: 'lab-out'});
    form.addEventListener('submit', async (ev) => {
      ev.preventDefault();
      const f = new FormData(form);
      const body = {
        kind: f.get('kind'),
        profile: profiles[0],
        measurement_ids: list.map((x) => x.id).slice(0, 50)
      };
      if (body.kind === 'fit')
        body.free = f.get('free').split(',').map((s) => s.trim()).filter(Boolean);
      if (f.get('deadline')) body.deadline = Number(f.get('deadline'));
      try {
        const job = await api('POST', '/api/v1/lab/jobs', body);
        go('/lab/jobs/' + job.id);
      } catch (e) {
        fill(out, errorBox(e, form));
      }
    });
    const jobs = await api('GET', '/api/v1/lab/jobs');
    page(
        'Lab', pickedBar(),
        profiles.length > 1 ?
            h('p', {class: 'error'},
              'The picked units belong to several profiles: pick units of one profile.') :
            null,
        form, out, h('h2', {}, 'Jobs'),
        table(
            ['Job', 'Kind', 'Profile', 'State', 'Progress', 'Submitted by'],
            (jobs.jobs || [])
                .map(
                    (j) =>
                        [h('a', {href: '#/lab/jobs/' + j.id}, '#' + j.id), j.kind,
                         (j.profile || '') + (j.profile_version ? ' v' + j.profile_version : ''),
                         j.state, pct(j.progress), j.submitted_by || '']),
            {class: 'jobs'}));
  });
  route('/lab/jobs/(\\d+)', async (p, id) => {
    const out = h('div', {});
    page('Lab job #' + id, out);
    await followJob(id, out, (res, job) => labResultView(job));
  });
  // Polls a job until it ends, with its progress on screen; then shows `view(result, job)`.
  async function followJob(id, out, view) {
    const bar =
        h('progress', {class: 'progress', max: 1, value: 0, 'aria-label': 'progress of job ' + id});
    const text = h('p', {class: 'progress-text', 'aria-live': 'polite'}, 'queued');
    const cancel =
        h('button', {
          type: 'button',
          onclick: () =>
              api('DELETE', '/api/v1/lab/jobs/' + id).catch((e) => toast(e.message, true))
        },
          'Cancel');
    const box = h('div', {class: 'job', dataset: {job: id}}, bar, text, cancel);
    add(out, box);
    for (;;) {
      let job;
      try {
        job = await api('GET', '/api/v1/lab/jobs/' + id);
      } catch (e) {
        fill(box, errorBox(e));
        return;
      }
      bar.value = job.progress || 0;
      text.textContent = job.state + (job.progress_text ? ': ' + job.progress_text : '');
      box.dataset.state = job.state;
      if (['done', 'failed', 'cancelled'].includes(job.state)) {
        cancel.remove();
        if (job.state === 'done')
          add(box, ...[].concat(view(job.result, job)));
        else
          add(box, errorBox(
              {message: (job.error && (job.error.code + ': ' + job.error.message)) || job.state}));
        return;
      }
      if (!document.body.contains(box)) return;  // the person went to another page
      await new Promise((r) => setTimeout(r, 700));
    }
  }
  function labResultView(job) {
    const r = job.result || {};
    const out = [];
    if (job.kind === 'diagnose') {
      out.push(h('p', {class: 'lab-verdict'}, h('strong', {}, r.verdict), ' — ', r.summary || ''));
      const cands = r.candidates || [];
      const base = r.baseline_worst_ratio;
      if (cands.length) {
        const top = cands.slice(0, 12);
        const x = top.map((_, i) => i + 1);
        const fig = chart(
            'worst residual / noise before and after each candidate (rank on x)', {
              series: [
                {label: 'rank'}, {label: 'before (profile model)', stroke: '#57606a', dash: [5, 4]},
                {
                  label: 'after the candidate',
                  stroke: '#c21d1d',
                  fill: 'rgba(194,29,29,.55)',
                  paths: bars
                },
                {label: 'noise', stroke: '#1a7f37'}
              ],
              scales: {x: {time: false, range: [0.4, top.length + 0.6]}},
              axes: [{label: 'candidate rank'}, {label: 'residual / noise'}],
            },
            [x, x.map(() => base), top.map((c) => c.worst_ratio), x.map(() => 1)], 240);
        fig.classList.add('candidates-chart');
        out.push(
            fig,
            table(
                ['#', 'Candidate', 'Values', 'Explains', 'Worst / noise after', 'ΔBIC', ''],
                top.map(
                    (c, i) =>
                        [String(i + 1), (c.effect || '') + (c.channel ? ' on ' + c.channel : ''),
                         Object.entries(c.params || {})
                             .map(([k, v]) => k + ' = ' + fmt(v))
                             .join(', '),
                         pct(c.explained), fmt(c.worst_ratio, 3), fmt(c.delta_bic, 3),
                         [h('button', {
                            type: 'button',
                            class: 'overlay-button',
                            onclick: () => showOverlay(job, i, overlayBox)
                          }, 'Overlay'),
                          ' ',
                          i === 0 || c.ok ? h('button', {
                            type: 'button',
                            class: 'apply',
                            onclick: (ev) => applyCandidate(job, i, ev.target)
                          }, 'Apply as new version') : '']]),
                {numeric: [3, 4, 5], class: 'candidates'}));
        out.push(signatureCharts(r));
        const overlayBox = h('div', {class: 'overlays'});
        out.push(h('h2', {}, 'Measured against the model, before and after the candidate'), overlayBox);
        showOverlay(job, 0, overlayBox);
      }
    } else if (job.kind === 'fit') {
      out.push(
          h('pre', {}, JSON.stringify(r, null, 1).slice(0, 4000)),
          h('button',
            {type: 'button', class: 'apply', onclick: (ev) => applyCandidate(job, 0, ev.target)},
            'Apply the fitted values as a new version'));
    } else if (job.kind === 'compare') {
      out.push(compareView(r));
    } else if (job.kind === 'reevaluate') {
      out.push(...reevaluationView(r));
    }
    return out;
  }
  // The baseline's and each candidate's residual per channel: what the residual looks like
  // before and after (RMS per channel; the traces themselves are in the compare report).
  function signatureCharts(r) {
    const chans = Object.keys(r.baseline || {});
    if (!chans.length) return null;
    const top = (r.candidates || []).slice(0, 6);
    return table(
        ['Channel', 'Before: RMS', ...top.map((c, i) => '#' + (i + 1) + ' ' + (c.effect || ''))],
        chans.map(
            (ch) =>
                [ch, fmt(r.baseline[ch].rms),
                 ...top.map((c) => fmt(c.after && c.after[ch] ? c.after[ch].rms : null))]),
        {numeric: [1, 2, 3, 4, 5, 6, 7], class: 'signatures'});
  }
  // compare: per trace and channel the deviation, and the signatures as charts (chirp
  // amplitude ratio, velocity bins, motor orders).
  function compareView(r) {
    const box = h('div', {class: 'compare'});
    for (const tr of r.traces || []) {
      add(box, h('h3', {}, tr.source + ' (' + tr.test + ')'));
      add(box, table(
          ['Channel', 'RMS', 'max |dev|', 'fit %', 'RMS / noise'],
          Object.entries(tr.channels || {})
              .map(
                  ([ch, c]) =>
                      [ch + ' [' + (c.unit || '') + ']', fmt(c.rms), fmt(c.max_abs),
                       fmt(c.fit_percent, 3), fmt(c.ratio, 3)]),
          {numeric: [1, 2, 3, 4]}));
      for (const [ch, c] of Object.entries(tr.channels || {})) {
        if (c.chirp && c.chirp.frequency) {
          add(box, chart(
              ch + ': amplitude ratio measured / model against frequency', {
                series: [
                  {label: 'f [Hz]'}, {label: 'ratio', stroke: '#0b5cad'},
                  {label: '1', stroke: '#57606a', dash: [4, 3]}
                ],
                scales: {x: {time: false}},
                axes: [{label: 'f [Hz]'}, {}],
              },
              [c.chirp.frequency, c.chirp.amplitude_ratio, c.chirp.frequency.map(() => 1)], 200));
        }
        const v = c.velocity && (c.velocity.omega_pg || c.velocity.v_r);
        if (v && v.bins && v.bins.length) {
          add(box, chart(
              ch + ': mean residual against velocity [' + v.unit + ']', {
                series: [
                  {label: 'v'}, {label: 'mean residual', stroke: '#8250df', points: {show: true}}
                ],
                scales: {x: {time: false}},
                axes: [{label: 'velocity [' + v.unit + ']'}, {}],
              },
              [v.bins.map((b) => (b.v_lo + b.v_hi) / 2), v.bins.map((b) => b.mean)], 200));
        }
        if (c.motor_orders && c.motor_orders.orders) {
          add(box, chart(
              ch + ': residual amplitude per motor order', {
                series: [
                  {label: 'order'},
                  {label: 'amplitude', fill: 'rgba(11,92,173,.6)', stroke: '#0b5cad', paths: bars}
                ],
                scales: {x: {time: false}},
                axes: [{label: 'order'}, {}],
              },
              [c.motor_orders.orders, c.motor_orders.amplitude], 180));
        }
      }
    }
    return box;
  }
  // The job's runs as time series (GET /api/v1/lab/jobs/{id}/overlay): per run and channel the
  // measurement, the profile's model (before) and the model with the candidate (after), and
  // the residual of each; the legend carries the RMS of each residual against the noise.
  async function showOverlay(job, candidate, box) {
    fill(box, h('p', {class: 'muted'}, 'Simulating the runs before and after…'));
    let o;
    try {
      o = await api('GET', '/api/v1/lab/jobs/' + job.id + '/overlay' +
                               qs(job.kind === 'diagnose' ? {candidate} : {}));
    } catch (e) {
      fill(box, errorBox(e));
      return;
    }
    const out = [];
    if (o.after_model && o.after_model.change) out.push(h('p', {}, 'after = ' + o.after_model.change));
    if (o.after_error) out.push(h('p', {class: 'error'}, o.after_error));
    for (const run of o.runs || []) {
      for (const [name, c] of Object.entries(run.channels || {})) {
        const ratio = (v) => (c.noise ? fmt(v / c.noise, 3) + '× noise' : fmt(v));
        const series = [
          {label: 't [s]'}, {label: 'measured', stroke: '#1b1f24', width: 1.2},
          {label: 'model before (' + ratio(c.rms_before) + ')', stroke: '#57606a', dash: [6, 4], width: 1.5}
        ];
        const data = [run.t, c.measured, c.before];
        if (c.after) {
          series.push({label: 'model after (' + ratio(c.rms_after) + ')', stroke: '#c21d1d', width: 1.5});
          data.push(c.after);
        }
        const fig = chart(run.serial + ' ' + run.test + ': ' + name + (c.unit ? ' [' + c.unit + ']' : ''), {
          series, scales: {x: {time: false}}, axes: [{label: 't [s]'}, {size: 70}]
        }, data, 220);
        fig.classList.add('overlay-chart');
        fig.dataset.rmsBefore = String(c.rms_before);
        fig.dataset.rmsAfter = String(c.rms_after);
        out.push(fig);
      }
    }
    if ((o.left_out || []).length) out.push(h('p', {class: 'muted'}, (o.left_out.length) + ' more runs not drawn'));
    fill(box, ...out);
  }
  async function applyCandidate(job, candidate, button) {
    button.disabled = true;
    try {
      const body = job.kind === 'diagnose' ? {candidate, force: candidate !== 0} : {};
      const r = await api('POST', '/api/v1/lab/jobs/' + job.id + '/apply', body);
      toast('stored as ' + (r.profile || job.profile) + ' v' + r.version);
      go('/profiles/' + encodeURIComponent(r.profile || job.profile));
    } catch (e) {
      button.disabled = false;
      toast(e.message, true);
    }
  }

  // ------------------------------------------------------------------------------------------
  // Tokens

  route('/tokens', async () => {
    if (!can('admin')) {
      page('Tokens', h('p', {}, 'Tokens are managed by an admin.'));
      return;
    }
    const data = await api('GET', '/api/v1/tokens');
    const role =
        select('role', ['viewer', 'station', 'engineer', 'admin'].map((r) => [r, r]), 'viewer');
    const form =
        h('form', {class: 'filters', 'aria-label': 'Create a token'},
          field('Name', h('input', {name: 'name', required: true, size: 20})), field('Role', role),
          field('Station (station tokens)', h('input', {name: 'station', size: 14})),
          h('button', {type: 'submit', class: 'primary'}, 'Create'));
    const shown = h('div', {id: 'new-token'});
    form.addEventListener('submit', async (ev) => {
      ev.preventDefault();
      const f = new FormData(form);
      const body = {name: f.get('name').trim(), role: f.get('role')};
      if (f.get('station').trim()) body.station = f.get('station').trim();
      try {
        const t = await api('POST', '/api/v1/tokens', body);
        await renderTokens();
        fill(document.getElementById('new-token'),
                h('p', {}, 'The token of ' + body.name + ' — shown this once, copy it now:'),
                h('p', {class: 'secret'}, t.token));
      } catch (e) {
        fill(shown, errorBox(e, form));
      }
    });
    const rows = data.tokens.map(
        (t) =>
            [String(t.id), t.name, t.role, t.station || '', localTime(t.created_at),
             t.revoked_at ? 'revoked ' + localTime(t.revoked_at) : 'live',
             t.revoked_at ? '' :
                            h('button', {
                              type: 'button',
                              class: 'danger revoke',
                              onclick: async () => {
                                if (!confirm(
                                        'Revoke the token ' + t.name +
                                        '? Whoever uses it is locked out at once.'))
                                  return;
                                try {
                                  await api('DELETE', '/api/v1/tokens/' + t.id);
                                  toast(t.name + ' revoked');
                                  renderTokens();
                                } catch (e) {
                                  toast(e.message, true);
                                }
                              }
                            },
                              'Revoke')]);
    page(
        'Tokens', form, shown,
        table(
            ['Id', 'Name', 'Role', 'Station', 'Created', 'State', ''], rows,
            {class: 'tokens', numeric: [0]}));
  });
  async function renderTokens() {
    await routes.find((r) => r.re.test('/tokens')).render({});
  }

  // ------------------------------------------------------------------------------------------
  // Start

  async function start() {
    try {
      state.session = await api('GET', '/api/v1/session');
    } catch (e) {
      page('epsqc', errorBox(e));
      return;
    }
    document.getElementById('who').textContent =
        state.session.name + ' (' + state.session.role + ')';
    for (const el of document.querySelectorAll('[data-role]')) {
      if (!can(el.dataset.role)) el.remove();
    }
    window.addEventListener('hashchange', navigate);
    await navigate();
  }
  start();
})();
