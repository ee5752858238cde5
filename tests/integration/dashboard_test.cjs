// The dashboard in a real browser: Debian's chromium driven by playwright-core against
// daemons on loopback started here. Prints "N passed, M failed"; exits non-zero on any
// failure.
//   NODE_PATH=tools/node_modules ROOMTRACE_BIN=build/bin/roomtrace node tests/integration/dashboard_test.cjs
// RT_SCREENSHOTS=DIR also writes the job list and a result page as PNGs (docs/ uses them).
'use strict';
const { spawn, execFileSync } = require('child_process');
const crypto = require('crypto');
const fs = require('fs');
const os = require('os');
const path = require('path');
const { chromium } = require('playwright-core');
const { validate } = require('@readme/openapi-parser');

const BIN = process.env.ROOMTRACE_BIN || path.resolve(__dirname, '../../build/bin/roomtrace');
const SAMPLE = path.resolve(__dirname, '../../data/sample');
const SHOTS = process.env.RT_SCREENSHOTS || '';
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const JOB_TIMEOUT = 600e3;
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'roomtrace-dashboard-'));
const daemons = [];
let passed = 0, failed = 0;
const figures = {};

function check(name, ok, detail = '') {
  if (ok) passed++, console.log(`ok   ${name}`);
  else failed++, console.log(`FAIL ${name}${detail ? `: ${detail}` : ''}`);
  return ok;
}

function startDaemon(config) {
  const dir = fs.mkdtempSync(path.join(tmp, 'd-'));
  const cfg = path.join(dir, 'config.json');
  fs.writeFileSync(cfg, JSON.stringify(config));
  const p = spawn(BIN, ['serve', '--config', cfg, '--listen', '127.0.0.1:0', '--data', path.join(dir, 'data')], { stdio: ['ignore', 'ignore', 'pipe'] });
  daemons.push(p);
  let log = '';
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`daemon did not start: ${log}`)), 30e3);
    p.stderr.on('data', (d) => {
      log += d;
      const m = /listening on (http:\/\/127\.0\.0\.1:\d+)/.exec(log);
      if (m && !p.url) { p.url = m[1]; clearTimeout(timer); resolve(p); }
    });
    p.on('exit', (c) => reject(new Error(`daemon exited (${c}): ${log}`)));
  });
}

const sha256 = (s) => crypto.createHash('sha256').update(s).digest('hex');

async function newPage(browser, origin, viewport = { width: 1280, height: 800 }) {
  const ctx = await browser.newContext({ viewport, acceptDownloads: true });
  const page = await ctx.newPage();
  page.setDefaultTimeout(60e3);
  page.log = { requests: [], errors: [] };
  page.on('request', (r) => page.log.requests.push(r.url()));
  page.on('console', (m) => { if (m.type() === 'error') page.log.errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => page.log.errors.push(`pageerror: ${e.message}`));
  page.on('requestfailed', (r) => { if (!/^blob:/.test(r.url()) && r.failure()?.errorText !== 'net::ERR_ABORTED') page.log.errors.push(`requestfailed: ${r.url()} ${r.failure()?.errorText}`); });
  page.origin = origin;
  // Every status a job's row shows, from the moment the row appears: polling from the test
  // misses a state the page showed for less than one poll (a tiny job claimed at once).
  await ctx.addInitScript(() => {
    const log = (window.__rtStatus = {});
    const note = (el) => {
      const { id, status } = el.dataset || {};
      if (!id || !status) return;
      const seen = (log[id] ||= []);
      if (seen[seen.length - 1] !== status) seen.push(status);
    };
    new MutationObserver((ms) => {
      for (const m of ms) {
        if (m.type === 'attributes') note(m.target);
        for (const n of m.addedNodes || []) {
          if (n.nodeType !== 1) continue;
          if (n.matches('li[data-id]')) note(n);
          n.querySelectorAll?.('li[data-id]').forEach(note);
        }
      }
    }).observe(document, { subtree: true, childList: true, attributes: true, attributeFilter: ['data-status'] });
  });
  return page;
}

function offOrigin(page) {
  return page.log.requests.filter((u) => !u.startsWith(`${page.origin}/`) && !u.startsWith('blob:') && !u.startsWith('data:'));
}

// Chooses files in the page's file input, starts the job, returns its id.
async function submit(page, files) {
  const old = await page.textContent('.upload .msg');
  await page.setInputFiles('#files', files);
  await page.click('#start');
  const msg = await page.waitForFunction((old) => {
    const t = document.querySelector('.upload .msg')?.textContent || '';
    return t !== old && (/^Job j_[0-9a-f]+ created\./.test(t) || t.startsWith('Failed')) ? t : null;
  }, old, { timeout: 120e3 });
  const text = await msg.jsonValue();
  const m = /Job (j_[0-9a-f]+) created/.exec(text);
  if (!m) throw new Error(text);
  return m[1];
}

// Watches a job's row until it reaches a final state; returns the distinct statuses seen.
async function watch(page, id) {
  return page.evaluate(async ({ id, timeout }) => {
    const t0 = performance.now();
    for (;;) {
      const seen = window.__rtStatus?.[id] || [];
      const s = seen[seen.length - 1];
      if (s === 'successful' || s === 'failed' || s === 'dismissed') return seen.slice();
      if (performance.now() - t0 > timeout) return seen.concat('timeout');
      await new Promise((r) => setTimeout(r, 50));
    }
  }, { id, timeout: JOB_TIMEOUT });
}

// Share of canvas pixels whose colour is the wall colour under some light (Lambert shading
// scales the colour, which keeps its channel ratios).
async function wallPixels(page) {
  return page.evaluate(() => {
    const c = document.getElementById('view3d');
    const k = document.createElement('canvas');
    k.width = c.width, k.height = c.height;
    const g = k.getContext('2d');
    g.drawImage(c, 0, 0);
    const d = g.getImageData(0, 0, k.width, k.height).data;
    // Wall colour #e0c9a0: g/r 0.90, b/r 0.71.
    let n = 0, lit = 0;
    for (let i = 0; i < d.length; i += 4) {
      const [r, gg, b] = [d[i], d[i + 1], d[i + 2]];
      if (r < 40) continue;
      if (r !== 27 || gg !== 38 || b !== 49) lit++;
      if (Math.abs(gg / r - 0.9) < 0.05 && Math.abs(b / r - 0.72) < 0.08) n++;
    }
    return { wall: n / (d.length / 4), lit: lit / (d.length / 4), w: k.width, h: k.height };
  });
}

async function openResult(page, id, auth) {
  await page.goto(`${page.origin}/#/jobs/${id}`);
  await page.waitForSelector('#viewer[data-state="ready"]', { timeout: 120e3 });
  await page.waitForFunction(() => Number(document.getElementById('viewer').dataset.frames) > 0);
  const px = await wallPixels(page);
  check(`result ${id}: the canvas shows walls`, px.wall > 0.01, JSON.stringify(px));
  const model = await page.evaluate(async ({ id, h }) => (await fetch(`/v1/jobs/${id}/results`, { headers: h })).json(), { id, h: auth });
  const walls = new Set();
  for (const r of model.rooms || []) for (const s of r.surfaces || []) if (s.kind === 'wall' && s.labels_image) walls.add(s.id);
  await page.waitForFunction((n) => {
    const imgs = [...document.querySelectorAll('figure.wall img.labels')];
    imgs.forEach((i) => i.scrollIntoView());
    return imgs.length === n && imgs.every((i) => i.complete && i.naturalWidth > 0);
  }, walls.size, { timeout: 60e3 }).then(() => check(`result ${id}: ${walls.size} label images load`, walls.size > 0),
    (e) => check(`result ${id}: label images load`, false, e.message));
  const opRows = await page.$$eval('table.openings tbody tr', (r) => r.length);
  const opsInModel = (model.rooms || []).flatMap((r) => r.surfaces || []).filter((s) => s.kind === 'wall').reduce((a, s) => a + (s.openings || []).length, 0);
  check(`result ${id}: every opening listed (${opsInModel})`, opRows === opsInModel, `${opRows} rows`);
  const timings = await page.$$eval('table.timings tbody tr', (r) => r.length);
  check(`result ${id}: stage timings shown`, timings === Object.keys(model.stats?.timings_s || {}).length && timings > 0, `${timings}`);
  const links = await page.$$eval('a.download', (as) => as.map((a) => a.getAttribute('href')));
  const codes = await page.evaluate(async ({ links, h }) => Promise.all(links.map(async (l) => (await fetch(l, { headers: h })).status)), { links, h: auth });
  const job = await page.evaluate(async ({ id, h }) => (await fetch(`/v1/jobs/${id}`, { headers: h })).json(), { id, h: auth });
  if ((job.links?.artifacts || []).some((a) => a.name === 'plan.png')) {
    const plan = await page.waitForFunction(() => { const i = document.querySelector('img.plan'); return i && i.complete && i.naturalWidth > 0; }, null, { timeout: 30e3 }).then(() => true, () => false);
    check(`result ${id}: plan.png is shown`, plan);
  }
  check(`result ${id}: a download link per artifact (${links.length})`, links.length === (job.links?.artifacts || []).length && links.length >= 5);
  check(`result ${id}: every download link answers 200`, codes.every((c) => c === 200), JSON.stringify(codes));
  return { model, links };
}

async function main() {
  check('chromium present', fs.existsSync(CHROMIUM), CHROMIUM);
  const office = path.join(tmp, 'office');
  execFileSync(BIN, ['synth', '--preset', 'office', '--seed', '6', '--step', '0.25', '--cell', '0.1', '-o', office], { stdio: 'ignore' });
  const officeFiles = fs.readdirSync(office).filter((f) => f.endsWith('.ply') || f === 'scans.json').map((f) => path.join(office, f));
  const bad = path.join(tmp, 'broken.ply');
  fs.writeFileSync(bad, 'ply\nformat binary_little_endian 1.0\nelement vertex 100000\nproperty float x\nproperty float y\nproperty float z\nend_header\n' + 'x'.repeat(1000));

  const browser = await chromium.launch({
    executablePath: CHROMIUM, headless: true, timeout: 60e3,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader', '--use-angle=swiftshader'],
  });
  try {
    // ---- a loopback daemon without tokens ----
    const d = await startDaemon({ workers: 2 });
    const page = await newPage(browser, d.url);
    // A listener from the start: Playwright turns on file-chooser interception
    // asynchronously, and a chooser opened before that is missed.
    const choosers = [];
    page.on('filechooser', (c) => choosers.push(c));
    const t0 = Date.now();
    await page.goto(`${d.url}/`);
    await page.waitForSelector('#jobs[aria-busy="false"]', { state: 'attached' });
    const nav = await page.evaluate(() => {
      const n = performance.getEntriesByType('navigation')[0];
      const res = performance.getEntriesByType('resource');
      // Interactive: the job list is drawn (its buttons and the file chooser work from then on).
      const mark = performance.getEntriesByName('rt-jobs-listed')[0];
      return { bytes: n.transferSize + res.reduce((a, r) => a + r.transferSize, 0), interactive_ms: mark ? mark.startTime : Infinity,
        dom_content_loaded_ms: n.domContentLoadedEventEnd, files: res.length + 1 };
    });
    figures.jobs_page = nav;
    check('first load of the job list is under 1 MB', nav.bytes > 0 && nav.bytes <= 1e6, JSON.stringify(nav));
    // The target is 1 s on an idle machine (README); CI runs this beside other tests, so the
    // bound here is looser.
    const bound = Number(process.env.RT_INTERACTIVE_MS || 5000);
    check(`the job list is interactive in under ${bound} ms`, nav.interactive_ms < bound, `${nav.interactive_ms.toFixed(0)} ms (wall ${Date.now() - t0} ms)`);
    check('no sign-in on a daemon without tokens', (await page.$('#token')) === null);

    // Keyboard: Tab reaches the file chooser's button, Enter opens the chooser.
    let tabs = 0;
    while (tabs++ < 20 && (await page.evaluate(() => document.activeElement?.id)) !== 'choose') await page.keyboard.press('Tab');
    await page.keyboard.press('Enter');
    for (let i = 0; i < 100 && !choosers.length; i++) await new Promise((r) => setTimeout(r, 100));
    const chooser = choosers[0];
    check('the file chooser opens from the keyboard (Tab, Enter)', tabs <= 20 && !!chooser && chooser.isMultiple(),
      `${tabs} tabs, focus on ${await page.evaluate(() => document.activeElement?.outerHTML.slice(0, 80))}`);
    await chooser?.setFiles([]);

    const sampleId = await submit(page, [path.join(SAMPLE, 'scans.json'), path.join(SAMPLE, 'tiny_room.ply')]);
    const sampleSeen = await watch(page, sampleId);
    check('sample: accepted ... successful on the page', sampleSeen[0] === 'accepted' && sampleSeen.at(-1) === 'successful', sampleSeen.join(' > '));

    const officeId = await submit(page, officeFiles);
    const officeSeen = await watch(page, officeId);
    check('office: accepted > running > successful on the page', officeSeen.join(' > ') === 'accepted > running > successful', officeSeen.join(' > '));

    const badId = await submit(page, [bad]);
    check('corrupt upload: the job fails', (await watch(page, badId)).at(-1) === 'failed');
    const api = await page.evaluate(async (id) => (await fetch(`/v1/jobs/${id}`)).json(), badId);
    const shown = await page.textContent(`#jobs li[data-id="${badId}"] .job-error`);
    check('corrupt upload: its error text is shown', !!api.error && shown.includes(api.error), `${shown} / ${api.error}`);

    // Retry runs the same input again as a new job; Cancel dismisses.
    const before = await page.$$eval('#jobs li', (l) => l.length);
    await page.click(`#jobs li[data-id="${badId}"] >> text=Retry`);
    await page.waitForFunction((n) => document.querySelectorAll('#jobs li').length === n + 1, before);
    const retryId = await page.$eval('#jobs li', (l) => l.dataset.id);
    const why = /truncated: .*/.exec(api.error)?.[0] || api.error;  // the error names the job's own folder
    check('retry: a new job over the same input fails the same way', retryId !== badId && (await watch(page, retryId)).at(-1) === 'failed' &&
      (await page.textContent(`#jobs li[data-id="${retryId}"] .job-error`)).includes(why), `${retryId}: ${why}`);
    const cancelId = await submit(page, officeFiles);
    await page.click(`#jobs li[data-id="${cancelId}"] >> text=Cancel`);
    check('cancel: the job is dismissed', (await watch(page, cancelId)).at(-1) === 'dismissed');

    const order = await page.$$eval('#jobs li', (l) => l.map((x) => x.dataset.id));
    check('jobs newest first', order.indexOf(cancelId) < order.indexOf(officeId) && order.indexOf(officeId) < order.indexOf(sampleId), order.join(' '));
    const colours = await page.$$eval('#jobs .badge', (b) => b.map((x) => [x.textContent.trim(), getComputedStyle(x).backgroundColor]));
    check('status shown as text and colour', colours.some(([t]) => t.includes('Successful')) && colours.some(([t]) => t.includes('Failed')) &&
      new Set(colours.map(([, c]) => c)).size >= 3, JSON.stringify(colours.slice(0, 4)));
    if (SHOTS) await page.screenshot({ path: path.join(SHOTS, 'dashboard-jobs.png') });

    // The result page; three.js comes only now.
    const r0 = await page.evaluate(() => performance.getEntriesByType('resource').length);
    await openResult(page, officeId, {});
    const three = await page.evaluate((k) => performance.getEntriesByType('resource').slice(k).filter((r) => r.name.includes('/ui/')).reduce((a, r) => a + r.transferSize, 0), r0);
    figures.viewer_code_bytes = three;
    check('the 3D view\'s code (three.js) adds under 1 MB with the rest', three + nav.bytes <= 1e6, `${three} + ${nav.bytes}`);
    await page.check('#layer-points');
    const pts = Number(await page.getAttribute('#viewer', 'data-points'));
    check('the reconstructed cloud is drawn as points', pts > 1000, `${pts}`);
    await page.selectOption('#point-colour', 'source');
    await page.uncheck('#layer-wall');
    // The view redraws on its next frame: on a loaded machine that can take a while.
    let hidden = await wallPixels(page);
    for (const t0 = Date.now(); hidden.wall >= 0.01 && Date.now() - t0 < 15000;) {
      await page.waitForTimeout(250);
      hidden = await wallPixels(page);
    }
    await page.check('#layer-wall');
    check('the wall layer toggles', hidden.wall < 0.01, JSON.stringify(hidden));
    if (SHOTS) {
      await page.uncheck('#layer-points');
      await page.evaluate(() => window.scrollTo(0, 0));
      await page.screenshot({ path: path.join(SHOTS, 'dashboard-result.png'), fullPage: false });
      await (await page.$('section[aria-labelledby="walls-title"]')).screenshot({ path: path.join(SHOTS, 'dashboard-walls.png') });
    }
    await openResult(page, sampleId, {});

    // A result page loaded cold, as from a link: the page, its code and three.js, then the
    // model (artifacts not counted: they are the user's data, not the page).
    const cold = await newPage(browser, d.url);
    await cold.goto(`${d.url}/#/jobs/${officeId}`);
    await cold.waitForSelector('#viewer[data-state="ready"]', { timeout: 120e3 });
    const rc = await cold.evaluate(() => {
      const n = performance.getEntriesByType('navigation')[0];
      const res = performance.getEntriesByType('resource');
      const code = res.filter((r) => !r.name.includes('/v1/'));
      return { code_bytes: n.transferSize + code.reduce((a, r) => a + r.transferSize, 0), code_files: code.length + 1,
        artifact_bytes: res.filter((r) => r.name.includes('/artifacts/')).reduce((a, r) => a + r.transferSize, 0),
        model_drawn_ms: performance.getEntriesByName('rt-model-drawn')[0]?.startTime };
    });
    figures.result_page_cold = rc;
    check('a result page loads under 1 MB of page and code (three.js included)', rc.code_bytes <= 1e6, JSON.stringify(rc));
    check(`a result page draws its model in under ${4 * bound} ms`, rc.model_drawn_ms < 4 * bound, JSON.stringify(rc));
    check('cold result page: no console errors', cold.log.errors.length === 0 && offOrigin(cold).length === 0, cold.log.errors.join(' | '));
    await cold.close();

    // Narrow window: nothing wider than the screen.
    const narrow = await newPage(browser, d.url, { width: 400, height: 800 });
    await narrow.goto(`${d.url}/#/jobs/${officeId}`);
    await narrow.waitForSelector('#viewer[data-state="ready"]', { timeout: 120e3 });
    const over = await narrow.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    check('readable in a 400 px wide window (no sideways scrolling)', over <= 1, `${over} px too wide`);
    await narrow.goto(`${d.url}/#/jobs/j_000000000000000000000000`);
    await narrow.waitForSelector('.job-head .error');
    check('an unknown job says so', (await narrow.textContent('.job-head .error')).includes('No such job'));
    await narrow.close();

    // The API reference, and the document itself through a standard validator.
    await page.goto(`${d.url}/#/api`);
    await page.waitForSelector('.api .op');
    const doc = await (await fetch(`${d.url}/openapi.json`)).json();
    const nOps = Object.values(doc.paths).reduce((a, p) => a + Object.keys(p).filter((k) => k !== 'parameters').length, 0);
    check('the API page lists every operation', (await page.$$eval('.api .op', (o) => o.length)) === nOps);
    const refs = [];
    JSON.stringify(doc, (k, v) => { if (k === '$ref') refs.push(v); return v; });
    check('every $ref of /openapi.json is inside it', refs.length > 5 && refs.every((r) => r.startsWith('#/')), refs.filter((r) => !r.startsWith('#/')).join(' '));
    const v = await validate(structuredClone(doc));
    check('/openapi.json is valid OpenAPI 3.1 (@readme/openapi-parser)', v.valid, JSON.stringify(v.errors || v).slice(0, 800));
    const schema = await fetch(`${d.url}/schemas/model.schema.json`);
    check('/schemas/model.schema.json is served', schema.status === 200 && (await schema.json()).title?.includes('model.json'));

    check('loopback page: no request left the origin', offOrigin(page).length === 0, offOrigin(page).join(' '));
    check('loopback page: no console errors', page.log.errors.length === 0, page.log.errors.join(' | '));

    // ---- a daemon with tokens ----
    const t = await startDaemon({ workers: 1, tokens: [{ tenant: 'acme', sha256: sha256('secret-a') }, { tenant: 'globex', sha256: sha256('secret-b') }] });
    const B = { Authorization: 'Bearer secret-b' };
    const up = await (await fetch(`${t.url}/v1/uploads`, { method: 'POST', headers: { ...B, 'Content-Type': 'application/octet-stream' }, body: fs.readFileSync(path.join(SAMPLE, 'tiny_room.ply')) })).json();
    const other = await (await fetch(`${t.url}/v1/jobs`, { method: 'POST', headers: { ...B, 'Content-Type': 'application/json' }, body: JSON.stringify({ scans: [{ upload: up.id, format: 'ply', origin: [2, 1.5, 1.4] }] }) })).json();
    const tp = await newPage(browser, t.url);
    await tp.goto(`${t.url}/`);
    await tp.waitForSelector('#token');
    check('tokens: without a token the page asks for one', await tp.isVisible('#token'));
    await tp.fill('#token', 'not-the-token');
    await tp.click('form.signin button[type=submit]');
    await tp.waitForFunction(() => document.getElementById('token-error')?.textContent.length > 0);
    check('tokens: a wrong token is refused with a message', (await tp.textContent('#token-error')).includes('refused'));
    await tp.fill('#token', 'secret-a');
    await tp.click('form.signin button[type=submit]');
    await tp.waitForSelector('#jobs[aria-busy="false"]', { state: 'attached' });
    const acmeId = await submit(tp, [path.join(SAMPLE, 'scans.json'), path.join(SAMPLE, 'tiny_room.ply')]);
    check('tokens: the job runs', (await watch(tp, acmeId)).at(-1) === 'successful');
    const listed = await tp.$$eval('#jobs li', (l) => l.map((x) => x.dataset.id));
    check('tokens: another tenant\'s job is not listed', !listed.includes(other.id) && listed.includes(acmeId), listed.join(' '));
    await tp.reload();
    await tp.waitForSelector('#jobs[aria-busy="false"]', { state: 'attached' });
    check('tokens: the token survives a reload (session storage)', (await tp.$('#token')) === null);
    const { links } = await openResult(tp, acmeId, { Authorization: 'Bearer secret-a' });
    const anon = await (await fetch(`${t.url}${links[0]}`)).status;
    check('tokens: artifacts need the token', anon === 401, `${anon}`);
    const [dl] = await Promise.all([tp.waitForEvent('download'), tp.click('a.download >> text=model.json')]);
    const saved = path.join(tmp, 'model.json');
    await dl.saveAs(saved);
    check('tokens: a download link saves the file', JSON.parse(fs.readFileSync(saved, 'utf8')).schema?.startsWith('roomtrace.model/'));
    const errsBefore = tp.log.errors.length;
    await tp.goto(`${t.url}/#/jobs/${other.id}`);
    await tp.waitForSelector('.job-head .error');
    check('tokens: another tenant\'s job is not found by its address', (await tp.textContent('.job-head .error')).includes('No such job'));
    // That one 404 the browser logs is expected.
    const e404 = tp.log.errors.splice(errsBefore);
    check('tokens: the unknown job is a single 404', e404.length === 1 && e404[0].includes('404'), e404.join(' | '));
    await tp.click('button.link >> text=Sign out');
    await tp.waitForSelector('#token');
    check('tokens: sign out forgets the token', await tp.evaluate(() => sessionStorage.length === 0));
    check('token page: no request left the origin', offOrigin(tp).length === 0, offOrigin(tp).join(' '));
    // The one 401 a browser logs as a console error is the sign-in probe's; anything else counts.
    const errs = tp.log.errors.filter((e) => !/401 \(Unauthorized\)/.test(e));
    check('token page: no console errors but the expected 401s', errs.length === 0, errs.join(' | '));
  } finally {
    await browser.close();
  }
}

main().catch((e) => check('the test ran to its end', false, e.stack)).finally(async () => {
  await Promise.all(daemons.filter((p) => p.exitCode === null).map((p) => new Promise((resolve) => {
    const t = setTimeout(() => { p.kill('SIGKILL'); resolve(); }, 15e3);
    p.on('exit', () => { clearTimeout(t); resolve(); });
    p.kill('SIGTERM');
  })));
  fs.rmSync(tmp, { recursive: true, force: true });
  console.log(`figures ${JSON.stringify(figures)}`);
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed ? 1 : 0);
});
