// The plant console in a real browser: Debian's chromium, driven by puppeteer-core, against a
// real daemon on a real SQLite file, fed by real station submissions (docs/console.md, "Tests").
//
//   node tests/browser/console.test.mjs --epsqc build/release/epsqc --source . --out DIR
//
// It logs in, finds a failed unit, checks its chart shows the envelope and the marked samples,
// starts a diagnosis, watches its progress, applies the candidate, sees the error fall in the
// history chart, finds the failure in the shift page's Pareto, checks that a viewer sees no
// engineer buttons and gets 403 if it posts anyway, and that a change without the session's
// CSRF token is refused. Every page is checked with axe-core and written as a screenshot into
// DIR. A missing chromium fails the run; it never skips.
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import assert from 'node:assert/strict';

const require = createRequire(import.meta.url);
const args = Object.fromEntries(process.argv.slice(2).reduce((acc, a, i, all) => {
  if (a.startsWith('--')) acc.push([a.slice(2), all[i + 1]]);
  return acc;
}, []));
const epsqc = path.resolve(args.epsqc || 'build/release/epsqc');
const source = path.resolve(args.source || '.');
const outDir = path.resolve(args.out || 'build/release/tests/browser/screens');
const CHROMIUM = '/usr/bin/chromium';

let puppeteer;
try {
  puppeteer = (await import('puppeteer-core')).default;
} catch (e) {
  fail('puppeteer-core is not installed in tests/browser/node_modules (deploy/setup.sh installs it): ' + e.message);
}
if (!fs.existsSync(CHROMIUM)) fail('chromium is not installed (deploy/setup.sh installs it; a browser test fails, never skips)');
const axeSource = fs.readFileSync(require.resolve('axe-core/axe.min.js'), 'utf8');

function fail(message) {
  console.error('FAIL: ' + message);
  process.exit(1);
}

const results = [];
async function step(name, fn) {
  const t0 = Date.now();
  try {
    await fn();
    results.push({ name, ok: true });
    console.log('ok   ' + name + ' (' + ((Date.now() - t0) / 1000).toFixed(1) + ' s)');
  } catch (e) {
    results.push({ name, ok: false });
    console.log('FAIL ' + name + ': ' + (e && e.stack ? e.stack : e));
    throw e;
  }
}

// ------------------------------------------------------------------------------------------
// The daemon, its tokens and what the stations sent

const work = fs.mkdtempSync(path.join(os.tmpdir(), 'epsqc-browser-'));
fs.mkdirSync(outDir, { recursive: true });
const db = path.join(work, 'epsqc.sqlite');
// A shift calendar under which the units below (measured 18 to 50 minutes ago) fall in the shift
// running now, whatever the time of day: three 8 h shifts (UTC), the current one started 2 h
// ago. With the shipped calendar a run in the first 50 minutes after 06:00, 14:00 or 22:00
// found the failed units in the previous shift and the shift page without them.
const hhmm = (d) => d.toISOString().slice(11, 16);
const shiftStart = Math.floor((Date.now() - 2 * 3600e3) / 60e3) * 60e3;
const shifts = [0, 1, 2].map((k) => ({
  name: 'ABC'[k],
  start: hhmm(new Date(shiftStart + k * 8 * 3600e3)),
  end: hhmm(new Date(shiftStart + (k + 1) * 8 * 3600e3)),
}));
const config = path.join(work, 'epsqc.json');
fs.writeFileSync(config, JSON.stringify({ time_zone: 'UTC', shifts }));
const daemon = spawn(epsqc, ['serve', '--db', db, '--config', config, '--listen', '127.0.0.1:0', '--cause-budget', '30', '--workers', '2'],
  { stdio: ['ignore', 'pipe', 'pipe'] });
let daemonLog = '';
daemon.stderr.on('data', (d) => { daemonLog += d; });
const port = await new Promise((resolve, reject) => {
  let buf = '';
  const timer = setTimeout(() => reject(new Error('the daemon did not start in 60 s: ' + daemonLog)), 60000);
  daemon.stdout.on('data', (d) => {
    buf += d;
    for (const line of buf.split('\n')) {
      try {
        const j = JSON.parse(line);
        if (j.event === 'listening') { clearTimeout(timer); resolve(j.port); }
      } catch (e) { /* a partial line */ }
    }
  });
  daemon.on('exit', (code) => reject(new Error('the daemon exited with ' + code + ': ' + daemonLog)));
});
const base = 'http://127.0.0.1:' + port;
let browser = null;
function cleanup() {
  try { daemon.kill('SIGTERM'); } catch (e) { /* gone */ }
  fs.rmSync(work, { recursive: true, force: true });
}

function token(role, name, station) {
  const a = ['token', 'create', '--db', db, '--role', role, '--name', name];
  if (station) a.push('--station', station);
  const out = execFileSync(epsqc, a, { encoding: 'utf8' }).trim().split('\n');
  return out[out.length - 1].trim();
}
const tokens = {
  admin: token('admin', 'it-admin'),
  engineer: token('engineer', 'model-engineer'),
  viewer: token('viewer', 'line-lead'),
  station: token('station', 'eol-01', 'L1-EOL-01'),
};

// A unit's pulse trace as the station measures it: the paper model plus station noise (seeded),
// or with a hidden effect (rack friction) the profile does not have.
const paper = JSON.parse(fs.readFileSync(path.join(source, 'profiles/sp-eps-paper.json'), 'utf8'));
const hidden = structuredClone(paper);
hidden.model.effects.push({ type: 'rack_coulomb', params: { F: 40 } });
fs.writeFileSync(path.join(work, 'hidden.json'), JSON.stringify(hidden));
function trace(profileFile, seed, test = 'pulse') {
  const csv = execFileSync(epsqc, ['simulate', '--profile', profileFile, '--test', test, '--channels', 't,T_in,T_tb,theta_sw',
    '--noise', 'T_tb=0.005', '--noise', 'theta_sw=0.0005', '--seed', String(seed)], { encoding: 'utf8', maxBuffer: 64 << 20 });
  const lines = csv.split('\n').filter((l) => l && !l.startsWith('#'));
  const names = lines[0].split(',').map((n) => n.replace(/\[.*\]$/, ''));
  const cols = Object.fromEntries(names.map((n) => [n, []]));
  for (const l of lines.slice(1)) l.split(',').forEach((v, i) => cols[names[i]].push(Number(v)));
  return cols;
}
async function submit(serial, channels, minutesAgo, test = 'pulse') {
  const body = {
    serial, station: 'L1-EOL-01', line: 'L1', profile: 'sp-eps-paper', test,
    measured_at: new Date(Date.now() - minutesAgo * 60e3).toISOString(), channels,
  };
  const res = await fetch(base + '/api/v1/measurements', {
    method: 'POST', headers: { Authorization: 'Bearer ' + tokens.station, 'Content-Type': 'application/json' }, body: JSON.stringify(body),
  });
  const j = await res.json();
  assert.equal(res.status, 201, JSON.stringify(j));
  return j;
}

// ------------------------------------------------------------------------------------------
// The browser

const problems = [];
// Each person gets a browser context of their own (cookies are not shared between them).
async function newPage() {
  const context = await browser.createBrowserContext();
  const p = await context.newPage();
  await p.setViewport({ width: 1366, height: 768 });
  p.on('pageerror', (e) => problems.push('page error: ' + e.message));
  // A failed load is reported by its response (with its URL); the deliberate 401 (no session
  // yet) and 403s (the refused posts) are the tests' own.
  p.on('console', (m) => { if (m.type() === 'error' && !/^Failed to load resource/.test(m.text())) problems.push('console error: ' + m.text()); });
  p.on('response', (r) => { if (r.status() >= 400 && r.status() !== 401 && r.status() !== 403) problems.push(r.status() + ' ' + r.url()); });
  // The console's Content-Security-Policy must hold for everything it does (uPlot included).
  await p.evaluateOnNewDocument(() => {
    document.addEventListener('securitypolicyviolation', (e) => console.error('CSP violation: ' + e.violatedDirective + ' ' + e.blockedURI));
    // The console's requests under way, for settled() below.
    const inFlight = new Map();
    let next = 0;
    window.epsqcInFlight = () => [...inFlight.values()];
    const original = window.fetch;
    window.fetch = function (...a) {
      const id = next++;
      inFlight.set(id, String(a[0]));
      return original.apply(this, a).finally(() => inFlight.delete(id));
    };
  });
  return p;
}
async function login(p, who) {
  await p.goto(base + '/', { waitUntil: 'networkidle0' });
  assert.match(p.url(), /\/login\?next=/, 'without a session the console sends a person to the log-in page');
  await p.type('input[name=token]', tokens[who]);
  await Promise.all([p.waitForNavigation({ waitUntil: 'networkidle0' }), p.click('form button')]);
  await p.waitForFunction(() => document.getElementById('who').textContent.length > 0);
  const who_text = await p.$eval('#who', (el) => el.textContent);
  assert.ok(who_text.includes(who === 'admin' ? 'admin' : who), who_text);
}
async function axe(p, name) {
  await p.evaluate(axeSource);
  const r = await p.evaluate(async () => {
    // eslint-disable-next-line no-undef
    const res = await axe.run(document, { runOnly: { type: 'tag', values: ['wcag2a', 'wcag2aa'] } });
    return res.violations.map((v) => v.id + ' (' + v.impact + '): ' + v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(' | '));
  });
  assert.deepEqual(r, [], 'axe-core on ' + name + ':\n' + r.join('\n'));
}
async function shot(p, name) {
  await p.screenshot({ path: path.join(outDir, name + '.png'), fullPage: true });
}
async function show(p, hash, selector) {
  await p.evaluate((h) => { location.hash = h; }, hash);
  await p.waitForSelector(selector, { timeout: 30000 });
}
// The charts are drawn (by uPlot into canvases, the Pareto charts as SVG) once their figure is
// in the page; app.js marks each drawn figure data-drawn.
async function chartsDrawn(p, selector) {
  await p.waitForFunction((s) => [...document.querySelectorAll(s)].length > 0 &&
    [...document.querySelectorAll(s)].every((f) => f.querySelector('canvas') || (f.dataset.drawn && f.querySelector('svg'))), { timeout: 30000 }, selector);
}

// ------------------------------------------------------------------------------------------
// What every page must hold to (the sweep below)

// A page has settled when nothing is loaded any more, no placeholder of a part still loading is
// shown and every chart is drawn.
async function settled(p) {
  const busy = () => p.evaluate(() => {
    const main = document.getElementById('main');
    const pending = window.epsqcInFlight ? window.epsqcInFlight() : [];
    if (pending.length) return 'waits for ' + pending.join(', ');
    const loading = main.textContent.match(/Loading…|Searching…|Drawing the trace|Simulating the runs/);
    const undrawn = [...main.querySelectorAll('figure.chart')].filter((f) => !f.dataset.drawn && !f.querySelector('canvas'));
    return loading ? 'still shows "' + loading[0] + '"' : undrawn.length ? undrawn.length + ' charts not drawn' : '';
  });
  const deadline = Date.now() + 60000;
  // Quiet twice 150 ms apart: a part that loads after another has started by then.
  for (let quiet = 0; quiet < 2;) {
    const b = await busy();
    quiet = b ? 0 : quiet + 1;
    assert.ok(!b || Date.now() < deadline, p.url() + ': the page did not settle in 60 s: it ' + b);
    await new Promise((r) => setTimeout(r, 150));
  }
  await p.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}
// Every text a person sees that reads null, undefined, NaN or [object Object]: the visible text
// nodes of the body, the options of its selects, the values, placeholders, tooltips and
// accessible names of its elements, the page's title and the tick labels uPlot draws.
async function missingValuesShown(p) {
  return p.evaluate(() => {
    const bad = /\b(null|undefined|NaN)\b|\[object Object\]/;
    const out = [];
    const where = (el) => {
      const path = [];
      for (let e = el; e && e !== document.body && path.length < 4; e = e.parentElement) {
        path.unshift(e.tagName.toLowerCase() + (e.id ? '#' + e.id : '') + (e.classList.length ? '.' + [...e.classList].join('.') : ''));
      }
      return path.join(' > ');
    };
    const shown = (el) => el.checkVisibility({ checkOpacity: true, checkVisibilityCSS: true }) && el.getClientRects().length > 0;
    if (bad.test(document.title)) out.push('title: ' + JSON.stringify(document.title));
    const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
    for (let n = walker.nextNode(); n; n = walker.nextNode()) {
      const el = n.parentElement;
      if (!el || !bad.test(n.textContent) || el.closest('script, style, template')) continue;
      // An option is seen when its select is opened, a <title> as a tooltip of its parent.
      const holder = el.closest('option') ? el.closest('select') : el.closest('title') ? el.closest('title').parentElement : el;
      if (!holder || !shown(holder)) continue;
      out.push(where(el) + ': ' + JSON.stringify(n.textContent.trim().slice(0, 160)));
    }
    for (const el of document.body.querySelectorAll('*')) {
      if (!shown(el)) continue;
      for (const a of ['title', 'aria-label', 'placeholder', 'alt']) {
        const v = el.getAttribute(a);
        if (v && bad.test(v)) out.push(where(el) + ' [' + a + ']: ' + JSON.stringify(v.slice(0, 160)));
      }
      if ((el.tagName === 'INPUT' || el.tagName === 'TEXTAREA') && bad.test(el.value)) out.push(where(el) + ' value: ' + JSON.stringify(el.value));
    }
    for (const fig of document.querySelectorAll('figure')) {
      for (const a of (fig.epsqcPlot && fig.epsqcPlot.axes) || []) {
        for (const v of a._values || []) if (v !== null && v !== undefined && bad.test(String(v))) out.push(where(fig) + ' axis tick: ' + JSON.stringify(String(v)));
      }
    }
    return out;
  });
}
// The error panels of the page (app.js's errorBox: p.error[role=alert]; a toast in red; the
// page of a route that threw), with their text.
async function errorsShown(p) {
  return p.evaluate(() => {
    const out = [];
    const shown = (el) => el.checkVisibility({ checkVisibilityCSS: true }) && el.getClientRects().length > 0;
    for (const el of document.querySelectorAll('.error, [role=alert], #status.toast.error')) {
      if (shown(el) && el.textContent.trim()) out.push(el.textContent.trim().slice(0, 300));
    }
    const h1 = document.querySelector('main h1');
    if (h1 && /Something went wrong|Not found/.test(h1.textContent)) out.push('page: ' + h1.textContent);
    return out;
  });
}
// Chart labels that overlap: the SVG text of each figure (every pair, and each inside its
// chart), and the tick labels uPlot draws on each axis, from uPlot's own layout (their positions
// and the width the canvas measures for them).
async function labelOverlaps(p) {
  return p.evaluate(() => {
    const out = [];
    const hit = (a, b) => a.left < b.right - 0.5 && b.left < a.right - 0.5 && a.top < b.bottom - 0.5 && b.top < a.bottom - 0.5;
    [...document.querySelectorAll('main figure')].forEach((fig, k) => {
      const name = fig.getAttribute('aria-label') || 'figure ' + k;
      const boxes = [];
      for (const svg of fig.querySelectorAll('svg')) {
        const frame = svg.getBoundingClientRect();
        for (const t of svg.querySelectorAll('text')) {
          const b = t.getBoundingClientRect();
          if (!b.width || !b.height) continue;
          const text = t.firstChild ? t.firstChild.textContent : '';
          if (b.left < frame.left - 0.5 || b.right > frame.right + 0.5 || b.top < frame.top - 0.5 || b.bottom > frame.bottom + 0.5) out.push(name + ': "' + text + '" is cut off at the edge of its chart');
          boxes.push({ text, b });
        }
      }
      const u = fig.epsqcPlot;
      for (const [ai, a] of ((u && u.axes) || []).entries()) {
        if (!a.show || !a._show || !a._values || !a._splits || (u.scales[a.scale] && u.scales[a.scale].distr === 2)) continue;
        const horizontal = a.side % 2 === 0;
        if (horizontal && a._rotate) { out.push(name + ': axis ' + ai + ' has rotated labels (not checked)'); continue; }
        u.ctx.save();
        u.ctx.font = a.font[0];
        a._values.forEach((v, i) => {
          if (v === null || v === undefined || v === '') return;
          const text = String(v);
          const pos = u.valToPos(a._splits[i], a.scale, true);
          const w = u.ctx.measureText(text).width, size = a.font[1];
          // In canvas pixels, each axis on its own (uPlot keeps the axes apart).
          const b = horizontal ? { left: pos - w / 2, right: pos + w / 2, top: 0, bottom: size } :
            { left: 0, right: w, top: pos - size / 2, bottom: pos + size / 2 };
          boxes.push({ text: 'axis ' + ai + ' "' + text + '"', b, axis: ai });
        });
        u.ctx.restore();
      }
      for (let i = 0; i < boxes.length; i++) {
        for (let j = i + 1; j < boxes.length; j++) {
          if (boxes[i].axis !== boxes[j].axis) continue;
          if (hit(boxes[i].b, boxes[j].b)) out.push(name + ': "' + boxes[i].text + '" overlaps "' + boxes[j].text + '"');
        }
      }
    });
    return out;
  });
}
// One page of the console as `who` sees it: settled, no missing value shown as text, no chart
// label over another, no error panel; then its main form submitted as it stands (its default
// values) holds to the same.
// What is wrong is collected in `found` (every page is seen before the step fails).
async function checkPage(p, who, pg, found) {
  const where = who + ' on ' + pg.hash;
  await show(p, pg.hash, pg.ready);
  await settled(p);
  await shot(p, 'every-' + who + '-' + pg.name);
  const check = async (when) => {
    for (const x of await missingValuesShown(p)) found.push(where + when + ': a missing value shown as text: ' + x);
    for (const x of await labelOverlaps(p)) found.push(where + when + ': chart labels: ' + x);
    for (const x of await errorsShown(p)) found.push(where + when + ': an error is shown: ' + x);
  };
  await check('');
  if (pg.form) {
    const form = 'form[aria-label="' + pg.form + '"]';
    await p.waitForSelector(form + ' button[type=submit]:not([disabled])');
    await p.click(form + ' button[type=submit]');
    await settled(p);
    await p.waitForSelector(pg.ready, { timeout: 30000 });
    await settled(p);
    await check(', its form "' + pg.form + '" submitted with its defaults');
  }
}

try {
  const goodSeeds = [1, 2, 3, 4, 5, 6];
  for (const [i, seed] of goodSeeds.entries()) await submit('EPS-GOOD-' + (i + 1), trace(path.join(source, 'profiles/sp-eps-paper.json'), seed), 50 - i);
  // The station runs the paper's whole test plan (pulse, then chirp) on three of them: the SPC
  // page then has two tests to choose from.
  for (const i of [1, 2, 3]) {
    const chirp = await submit('EPS-GOOD-' + i, trace(path.join(source, 'profiles/sp-eps-paper.json'), 200 + i, 'chirp'), 44 - i, 'chirp');
    assert.equal(chirp.verdict, 'pass', JSON.stringify(chirp).slice(0, 400));
  }
  const bad = [];
  for (const i of [1, 2]) bad.push(await submit('EPS-BAD-' + i, trace(path.join(work, 'hidden.json'), 100 + i), 20 - i));
  assert.equal(bad[0].verdict, 'fail', JSON.stringify(bad[0]).slice(0, 400));

  browser = await puppeteer.launch({
    executablePath: CHROMIUM, headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage', '--disable-background-networking', '--disable-component-update', '--no-first-run'],
  });

  const eng = await newPage();
  await step('an engineer logs in with a token', async () => login(eng, 'engineer'));

  await step('the units page finds the failed units', async () => {
    await show(eng, '#/units?verdict=fail', 'table.units');
    const serials = await eng.$$eval('table.units tbody tr td:nth-child(2)', (tds) => tds.map((t) => t.textContent));
    assert.deepEqual(serials.sort(), ['EPS-BAD-1', 'EPS-BAD-2']);
    await axe(eng, 'units');
    await shot(eng, 'units');
  });

  await step("a failed unit's chart shows the envelope and the marked samples", async () => {
    await eng.click('table.units a[href="#/unit/EPS-BAD-1"]');
    await eng.waitForSelector('figure.trace-chart');
    await chartsDrawn(eng, 'figure.trace-chart');
    const charts = await eng.$$eval('figure.trace-chart', (fs) => fs.map((f) => ({
      channel: f.dataset.channel, outside: Number(f.dataset.outside), series: Number(f.dataset.series),
      legend: f.querySelector('.u-legend') ? f.querySelector('.u-legend').textContent : '' })));
    const tb = charts.find((c) => c.channel === 'T_tb');
    assert.ok(tb, JSON.stringify(charts));
    assert.ok(tb.outside > 0, 'the failed unit has samples outside its T_tb envelope: ' + JSON.stringify(tb));
    assert.match(tb.legend, /upper/);
    assert.match(tb.legend, /outside the band/);
    // The count marked is the count the verdict judged.
    const stored = await (await fetch(base + '/api/v1/measurements/' + bad[0].id, { headers: { Authorization: 'Bearer ' + tokens.viewer } })).json();
    assert.equal(tb.outside, stored.result.metrics.envelope.T_tb.samples_outside);
    const words = await eng.$eval('ul.violations', (u) => u.textContent);
    assert.match(words, /T_tb leaves its envelope/);
    const cause = await eng.$eval('table.causes', (t) => t.textContent);
    assert.match(cause, /rack/);
    await axe(eng, 'unit');
    await shot(eng, 'unit');
  });

  let jobId;
  await step('an engineer starts a diagnosis on it and watches its progress', async () => {
    await eng.click('#open-in-lab');
    await eng.waitForSelector('#start-job:not([disabled])');
    await Promise.all([eng.waitForFunction(() => /#\/lab\/jobs\/\d+/.test(location.hash)), eng.click('#start-job')]);
    jobId = await eng.evaluate(() => location.hash.match(/jobs\/(\d+)/)[1]);
    await eng.waitForSelector('div.job progress');
    const seen = new Set();
    const deadline = Date.now() + 240e3;
    for (;;) {
      const s = await eng.$eval('div.job', (d) => ({ state: d.dataset.state || '', text: d.querySelector('.progress-text').textContent, value: d.querySelector('progress') ? d.querySelector('progress').value : null }));
      seen.add(s.state);
      if (s.state === 'done' || s.state === 'failed' || s.state === 'cancelled') { assert.equal(s.state, 'done', s.text); break; }
      assert.ok(Date.now() < deadline, 'the diagnosis did not end in 240 s: ' + s.text);
      await new Promise((r) => setTimeout(r, 300));
    }
    assert.ok(seen.has('running') || seen.has('queued'), 'progress was shown while it ran: ' + [...seen]);
    const verdict = await eng.$eval('.lab-verdict', (p) => p.textContent);
    assert.match(verdict, /explained/);
    const top = await eng.$eval('table.candidates tbody tr td:nth-child(2)', (td) => td.textContent);
    assert.match(top, /rack_coulomb/);
    await chartsDrawn(eng, 'figure.candidates-chart');
    // The overlay of the best candidate: the model after it is far closer to the measurement.
    await eng.waitForSelector('figure.overlay-chart', {timeout: 60000});
    await chartsDrawn(eng, 'figure.overlay-chart');
    const overlays = await eng.$$eval('figure.overlay-chart', (fs) => fs.map((f) => ({before: Number(f.dataset.rmsBefore), after: Number(f.dataset.rmsAfter)})));
    assert.ok(overlays.length >= 2, JSON.stringify(overlays));
    for (const ov of overlays) assert.ok(ov.after < 0.7 * ov.before, 'after the candidate the residual falls: ' + JSON.stringify(ov));
    await axe(eng, 'lab job');
    await shot(eng, 'lab');
  });

  await step('applying the candidate stores a version whose history shows the error falling', async () => {
    await Promise.all([eng.waitForFunction(() => location.hash.startsWith('#/profiles/')), eng.click('table.candidates button.apply')]);
    await eng.waitForSelector('figure.history-chart');
    await chartsDrawn(eng, 'figure.history-chart');
    const errors = JSON.parse(await eng.$eval('figure.history-chart', (f) => f.dataset.errors));
    assert.ok(errors.length > 0);
    for (const series of errors) {
      const defined = series.filter((v) => v !== null);
      assert.ok(defined.length >= 2, JSON.stringify(errors));
      assert.ok(defined[defined.length - 1] < defined[0], 'the error falls from the first version to the last: ' + JSON.stringify(series));
    }
    const versions = await eng.$$eval('table.versions tbody tr', (rows) => rows.length);
    assert.ok(versions >= 2);
    await axe(eng, 'profile');
    await shot(eng, 'profile');
  });

  await step('activating a version asks for a reason and keeps it in the audit log', async () => {
    await eng.click('table.versions button.activate');
    await eng.waitForSelector('dialog[open] textarea');
    await eng.type('dialog[open] textarea', 'rack friction added after the diagnosis of EPS-BAD-1');
    await eng.click('#confirm-activate');
    await eng.waitForFunction(() => document.querySelector('table.audit') && /rack friction added/.test(document.querySelector('table.audit').textContent), { timeout: 15000 });
  });

  await step('re-evaluating the stored units against the new version lists the verdicts it would change', async () => {
    const buttons = await eng.$$('table.versions button.reevaluate');
    assert.equal(buttons.length, 2);
    await buttons[1].click();  // v2: the model with the rack friction
    await eng.waitForSelector('#job-out div.job[data-state="done"] table.changed', { timeout: 120000 });
    const changed = await eng.$$eval('#job-out table.changed tbody tr', (rows) => rows.map((r) => [...r.cells].slice(1, 4).map((c) => c.textContent)));
    // v2's benchmark has the 40 N rack friction: the six good units, which have none, would now
    // fail (in both tests, the three with a chirp); the two failed ones stay failed (they never
    // reach the final angle the band asks for, whatever the model), so they are not listed.
    assert.deepEqual(changed.map((c) => c.join(' ')).sort(),
      [1, 1, 2, 2, 3, 3, 4, 5, 6].map((i) => 'EPS-GOOD-' + i + ' pass fail'));
    await shot(eng, 'reevaluation');
  });

  await step('a teach-in from units picked on the units page stores a new, inactive version', async () => {
    await show(eng, '#/units?verdict=pass', 'table.units');
    await eng.evaluate(() => sessionStorage.removeItem('epsqc.picked'));
    await show(eng, '#/units?verdict=pass&test=pulse', 'table.units');
    const boxes = await eng.$$('table.units tbody input[type=checkbox]');
    assert.ok(boxes.length >= 5, 'six good units are listed: ' + boxes.length);
    for (const box of boxes.slice(0, 5)) await box.click();
    assert.match(await eng.$eval('#picked', (d) => d.textContent), /^5 picked/);
    await show(eng, '#/profiles/sp-eps-paper', 'form[aria-label="Teach in"] button:not([disabled])');
    await eng.click('form[aria-label="Teach in"] button');
    await eng.waitForFunction(() => /Stored as v3/.test(document.querySelector('form[aria-label="Teach in"]').parentElement.textContent), { timeout: 60000 });
    const versions = await (await fetch(base + '/api/v1/profiles/sp-eps-paper', { headers: { Authorization: 'Bearer ' + tokens.viewer } })).json();
    assert.equal(versions.latest_version, 3);
    assert.equal(versions.active_version, 2, 'a teach-in does not activate its version');
  });

  await step("the shift page shows the failure in the Pareto", async () => {
    await show(eng, '#/shift', 'figure.pareto-cause');
    await chartsDrawn(eng, 'figure.pareto-cause');
    const pareto = await eng.$eval('figure.pareto-cause table', (t) => t.textContent);
    assert.match(pareto, /rack friction \(rack_coulomb\)/);
    // Units by their unit verdict over the plan (pulse, then chirp): the two failed pulses fail
    // their units; the good units that ran no chirp are incomplete, not passed.
    const notPassed = await eng.$$eval('table.not-passed tbody tr', (rows) => rows.map((r) => r.cells[0].textContent + ' ' + r.cells[5].textContent));
    assert.deepEqual(notPassed.sort(), ['EPS-BAD-1 fail', 'EPS-BAD-2 fail', 'EPS-GOOD-4 incomplete', 'EPS-GOOD-5 incomplete', 'EPS-GOOD-6 incomplete']);
    await axe(eng, 'shift');
    await shot(eng, 'shift');
  });

  await step('a change without the session\'s CSRF token is refused', async () => {
    const r = await eng.evaluate(async () => {
      const res = await fetch('/api/v1/profiles/sp-eps-paper/activate', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ version: 1 }) });
      return { status: res.status, body: await res.json() };
    });
    assert.equal(r.status, 403);
    assert.equal(r.body.error.code, 'csrf_token');
  });

  await step('the keyboard reaches every page from the navigation', async () => {
    await eng.evaluate(() => document.querySelector('nav a[data-nav="profiles"]').focus());
    await eng.keyboard.press('Enter');
    await eng.waitForFunction(() => location.hash === '#/profiles');
    await eng.waitForSelector('main table');
  });

  const admin = await newPage();
  await step('an admin creates a token (shown once) and revokes it', async () => {
    await login(admin, 'admin');
    await show(admin, '#/tokens', 'table.tokens');
    await admin.type('form.filters input[name=name]', 'eol-02-tablet');
    await admin.click('form.filters button[type=submit]');
    await admin.waitForSelector('#new-token .secret');
    const secret = await admin.$eval('#new-token .secret', (p) => p.textContent);
    assert.match(secret, /^[0-9a-f]{64}$/);
    const works = await fetch(base + '/api/v1/profiles', { headers: { Authorization: 'Bearer ' + secret } });
    assert.equal(works.status, 200);
    await axe(admin, 'tokens');
    await shot(admin, 'tokens');
    admin.on('dialog', (d) => d.accept());
    const rows = await admin.$$('table.tokens tbody tr');
    for (const row of rows) {
      const name = await row.$eval('td:nth-child(2)', (td) => td.textContent);
      if (name === 'eol-02-tablet') { await (await row.$('button.revoke')).click(); break; }
    }
    await admin.waitForFunction(() => [...document.querySelectorAll('table.tokens tbody tr')].some((r) => r.cells[1].textContent === 'eol-02-tablet' && /revoked/.test(r.cells[5].textContent)));
    const revoked = await fetch(base + '/api/v1/profiles', { headers: { Authorization: 'Bearer ' + secret } });
    assert.equal(revoked.status, 401);
  });

  await step('SPC charts a station metric', async () => {
    await show(admin, '#/spc?station=L1-EOL-01&metric=rms.T_tb', 'figure.spc-i');
    await chartsDrawn(admin, 'figure.spc-i');
    await admin.waitForSelector('table.capability');
    await axe(admin, 'spc');
    await shot(admin, 'spc');
  });

  const viewer = await newPage();
  await step('a viewer sees no engineer buttons and gets 403 if it posts anyway', async () => {
    await login(viewer, 'viewer');
    const nav = await viewer.$$eval('nav a', (as) => as.map((a) => a.textContent));
    assert.ok(!nav.includes('Lab') && !nav.includes('Tokens'), JSON.stringify(nav));
    await show(viewer, '#/unit/EPS-BAD-1', 'section.attempt');
    assert.equal(await viewer.$('#open-in-lab'), null);
    await show(viewer, '#/profiles/sp-eps-paper', 'table.versions');
    assert.equal(await viewer.$('table.versions button'), null);
    const r = await viewer.evaluate(async () => {
      const s = await (await fetch('/api/v1/session')).json();
      const res = await fetch('/api/v1/profiles/sp-eps-paper/activate', { method: 'POST', headers: { 'Content-Type': 'application/json', 'X-CSRF-Token': s.csrf_token }, body: JSON.stringify({ version: 1, reason: 'viewer tries' }) });
      return { status: res.status, body: await res.json(), role: s.role };
    });
    assert.equal(r.role, 'viewer');
    assert.equal(r.status, 403, JSON.stringify(r.body));
    assert.equal(r.body.error.code, 'forbidden');
    await shot(viewer, 'viewer-profile');
  });

  await step('every page, as an engineer and as a viewer at 1366×768, shows no missing value as text, no overlapping chart label and no error from its own controls', async () => {
    const pages = [
      { name: 'units', hash: '#/units', ready: 'table.units', form: 'Search units' },
      { name: 'unit-failed', hash: '#/unit/EPS-BAD-1', ready: 'section.attempt figure.trace-chart' },
      { name: 'unit-two-tests', hash: '#/unit/EPS-GOOD-1', ready: 'section.attempt figure.trace-chart' },
      { name: 'shift', hash: '#/shift', ready: 'figure.pareto-cause', form: 'Choose a shift' },
      // The first view of SPC: a station that runs two tests, nothing chosen yet.
      { name: 'spc', hash: '#/spc', ready: 'figure.spc-i', form: 'Choose a chart' },
      { name: 'profiles', hash: '#/profiles', ready: 'main table' },
      { name: 'profile', hash: '#/profiles/sp-eps-paper', ready: 'table.versions', form: 'Compare versions' },
      { name: 'lab', hash: '#/lab', ready: 'main h1' },
      { name: 'tokens', hash: '#/tokens', ready: 'main h1' },
    ];
    const found = [];
    for (const pg of [...pages, { name: 'lab-job', hash: '#/lab/jobs/' + jobId, ready: 'div.job[data-state="done"] table.candidates' }]) await checkPage(eng, 'engineer', pg, found);
    // The engineer had five units picked (the teach-in's), the viewer none: the bar of picks
    // was seen both ways.
    await show(eng, '#/units', '#picked');
    assert.match(await eng.$eval('#picked', (d) => d.textContent), /^5 picked/);
    // Cleared on the Units page (its own button), the Lab has nothing to start a job from.
    await eng.click('#picked button');
    await eng.waitForFunction(() => /^0 picked/.test(document.getElementById('picked').textContent));
    await checkPage(eng, 'engineer', { name: 'lab-nothing-picked', hash: '#/lab', ready: '#start-job[disabled]' }, found);
    // The viewer's first visit: nothing picked in its tab.
    for (const pg of pages) await checkPage(viewer, 'viewer', pg, found);
    assert.deepEqual(found, [], found.length + ' problems:\n' + found.join('\n'));
    // SPC chose the first test of the plan and said so; its Test control offers both tests.
    await show(viewer, '#/spc', 'figure.spc-i');
    const spc = await viewer.evaluate(() => ({
      tests: [...document.querySelectorAll('select[name=test] option')].map((o) => o.value),
      test: document.querySelector('select[name=test]').value,
      note: (document.querySelector('p.test-default') || {}).textContent || '',
    }));
    assert.deepEqual(spc.tests.sort(), ['chirp', 'pulse'], JSON.stringify(spc));
    assert.equal(spc.test, 'pulse', JSON.stringify(spc));
    assert.match(spc.note, /first test of the test plan/);
    // The other test, chosen on the page: its chart, no error.
    await viewer.select('select[name=test]', 'chirp');
    await viewer.click('form[aria-label="Choose a chart"] button[type=submit]');
    await viewer.waitForFunction(() => /test=chirp/.test(location.hash));
    await settled(viewer);
    assert.match(await viewer.$eval('figure.spc-i', (f) => f.getAttribute('aria-label')), /test chirp/);
    assert.deepEqual(await errorsShown(viewer), []);
    // A period the route refuses cannot be sent: the page says what to change.
    await viewer.$eval('input[name=to]', (i) => { i.value = '2026-01-01T00:00'; });
    await viewer.$eval('input[name=from]', (i) => { i.value = '2026-02-01T00:00'; });
    await viewer.click('form[aria-label="Choose a chart"] button[type=submit]');
    const said = await viewer.$eval('.form-problem', (d) => d.textContent);
    assert.match(said, /From must be before To: change From or To/);
    assert.match(await viewer.evaluate(() => location.hash), /test=chirp/, 'the refused period was not sent');
  });

  await step('no page raised a script error or broke the content security policy', async () => {
    assert.deepEqual(problems, []);
  });
} catch (e) {
  process.exitCode = 1;
} finally {
  if (browser) await browser.close().catch(() => {});
  cleanup();
  const failed = results.filter((r) => !r.ok).length;
  console.log(results.length + ' steps, ' + failed + ' failed; screenshots in ' + outDir);
  if (problems.length) console.log('problems seen:\n' + problems.join('\n'));
}
