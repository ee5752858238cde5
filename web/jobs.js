// The jobs page: upload scans (or a bundle) and create a job; the tenant's jobs, newest
// first, polled with If-None-Match so an idle list costs a 304 and no body.
import { api, send, Poller, ApiError } from './api.js';
import { h, clear, bytes, when, duration, toast } from './dom.js';
import { badge, stageBar, active } from './status.js';

const FORMATS = { ply: 'ply', xyz: 'xyz', txt: 'txt', pts: 'pts', pcd: 'pcd', '3d': 'uos', las: 'las', e57: 'e57' };
const BUNDLES = { tar: 'application/x-tar', zip: 'application/zip' };

function ext(name) {
  const m = /\.([A-Za-z0-9]+)$/.exec(name);
  return m ? m[1].toLowerCase() : '';
}

function idempotencyKey() {
  const b = new Uint8Array(16);
  crypto.getRandomValues(b);
  return Array.from(b, (x) => x.toString(16).padStart(2, '0')).join('');
}

function parseVec3(s) {
  const v = s.trim().split(/[\s,;]+/).filter(Boolean).map(Number);
  return v.length === 3 && v.every(Number.isFinite) ? v : null;
}

function uploadPanel(onCreated) {
  let staged = []; // {file, role: scan|manifest|bundle|unknown, format, origin input, row, bar, info}
  let manifest = null;
  const input = h('input', { id: 'files', type: 'file', multiple: true, class: 'visually-hidden', tabindex: -1, 'aria-hidden': 'true',
    accept: '.ply,.xyz,.txt,.pts,.pcd,.3d,.las,.e57,.json,.tar,.zip' });
  const choose = h('button', { type: 'button', id: 'choose', 'aria-describedby': 'drop-help', onclick: () => input.click() }, 'Choose files…');
  const drop = h('div', { class: 'drop' },
    h('strong', {}, 'Drop scan files here, or '), choose,
    h('span', { id: 'drop-help', class: 'muted' },
      'PLY, XYZ/TXT/PTS, PCD, LAS, 3DTK .3d, E57 — plus an optional scans.json manifest; or one .tar/.zip bundle holding scans.json and the scans.'));
  const list = h('ul', { class: 'staged', 'aria-label': 'Files to upload' });
  const profile = h('select', { id: 'profile' }, h('option', { value: '' }, 'auto (measured)'), h('option', { value: 'laser' }, 'laser'), h('option', { value: 'rgbd' }, 'rgbd'), h('option', { value: 'sparse' }, 'sparse'));
  const startBtn = h('button', { type: 'button', id: 'start', disabled: true }, 'Upload and start job');
  const clearBtn = h('button', { type: 'button', class: 'secondary', disabled: true }, 'Clear');
  const msg = h('p', { class: 'msg', role: 'status', 'aria-live': 'polite' });
  const warn = h('p', { class: 'warn', role: 'alert' });
  let busy = false;

  function refresh() {
    clear(list);
    const scans = staged.filter((s) => s.role === 'scan');
    const bundles = staged.filter((s) => s.role === 'bundle');
    for (const s of staged) list.append(s.row);
    startBtn.disabled = busy || !((scans.length > 0 && bundles.length === 0) || (bundles.length === 1 && scans.length === 0));
    clearBtn.disabled = busy || staged.length === 0;
    warn.textContent = bundles.length && scans.length ? 'A bundle goes alone: remove either the bundle or the scan files.' :
      bundles.length > 1 ? 'One bundle at a time.' : '';
  }

  function stage(file) {
    const e = ext(file.name);
    const s = { file, role: 'unknown', format: FORMATS[e] };
    if (e === 'json') s.role = 'manifest';
    else if (BUNDLES[e]) s.role = 'bundle';
    else if (s.format) s.role = 'scan';
    s.bar = h('progress', { max: 100, value: 0, 'aria-label': `upload of ${file.name}` });
    s.info = h('span', { class: 'muted rate' }, bytes(file.size));
    const remove = h('button', { type: 'button', class: 'link', 'aria-label': `Remove ${file.name}`,
      onclick: () => { staged = staged.filter((x) => x !== s); if (s.role === 'manifest') manifest = null; refresh(); } }, 'Remove');
    const what = s.role === 'scan' ? `scan (${s.format})` : s.role === 'manifest' ? 'manifest' : s.role === 'bundle' ? 'bundle' : 'not a known scan format (ignored)';
    const parts = [h('span', { class: 'fname' }, file.name), h('span', { class: 'muted' }, what)];
    if (s.role === 'scan') {
      s.origin = h('input', { type: 'text', inputmode: 'decimal', placeholder: 'x y z (optional)', class: 'origin',
        'aria-label': `scanner origin of ${file.name} in metres` });
      parts.push(h('label', { class: 'inline' }, 'origin ', s.origin));
    }
    s.row = h('li', {}, ...parts, s.bar, s.info, remove);
    return s;
  }

  async function add(files) {
    for (const f of files) {
      const s = stage(f);
      if (s.role === 'manifest') {
        try {
          manifest = JSON.parse(await f.text());
          if (!Array.isArray(manifest.scans)) throw new Error('no "scans" array');
        } catch (e) {
          manifest = null;
          toast(`${f.name}: not a scan manifest (${e.message})`);
          continue;
        }
        staged = staged.filter((x) => x.role !== 'manifest');
      }
      staged.push(s);
    }
    applyManifest();
    refresh();
  }

  function entryFor(name) {
    return manifest?.scans?.find((e) => typeof e.file === 'string' && e.file.split('/').pop() === name);
  }

  function applyManifest() {
    for (const s of staged) {
      if (s.role !== 'scan') continue;
      const e = entryFor(s.file.name);
      if (e?.origin && !s.origin.value) s.origin.value = e.origin.join(' ');
    }
  }

  async function start() {
    busy = true;
    refresh();
    msg.textContent = '';
    try {
      const bundle = staged.find((s) => s.role === 'bundle');
      let job;
      const progress = (s) => (sent, total, rate) => {
        s.bar.value = total ? (100 * sent) / total : 0;
        s.info.textContent = `${bytes(sent)} of ${bytes(total)} · ${bytes(rate)}/s`;
      };
      if (bundle) {
        msg.textContent = `Uploading ${bundle.file.name}…`;
        job = await send('/v1/jobs', bundle.file, BUNDLES[ext(bundle.file.name)], progress(bundle));
      } else {
        const scans = [];
        for (const s of staged.filter((x) => x.role === 'scan')) {
          msg.textContent = `Uploading ${s.file.name}…`;
          const up = await send('/v1/uploads', s.file, 'application/octet-stream', progress(s));
          const scan = { upload: up.id, format: s.format };
          const e = entryFor(s.file.name) || {};
          for (const k of ['format', 'columns', 'frame', 'pose']) if (e[k] !== undefined) scan[k] = e[k];
          if (s.origin.value.trim()) {
            const o = parseVec3(s.origin.value);
            if (!o) throw new ApiError(0, { detail: `${s.file.name}: the origin must be three numbers (x y z)` });
            scan.origin = o;
          }
          scans.push(scan);
        }
        const req = { scans };
        if (manifest?.units) req.units = manifest.units;
        if (profile.value) req.options = { profile: profile.value };
        msg.textContent = 'Creating the job…';
        job = await api('/v1/jobs', { method: 'POST', body: req, headers: { 'Idempotency-Key': idempotencyKey() } });
      }
      msg.textContent = `Job ${job.id} created.`;
      staged = [];
      manifest = null;
      onCreated(job);
    } catch (e) {
      msg.textContent = `Failed: ${e.message}`;
      msg.classList.add('error');
      setTimeout(() => msg.classList.remove('error'), 8000);
    } finally {
      busy = false;
      refresh();
    }
  }

  input.addEventListener('change', () => { add([...input.files]); input.value = ''; });
  for (const t of ['dragenter', 'dragover']) drop.addEventListener(t, (e) => { e.preventDefault(); drop.classList.add('over'); });
  for (const t of ['dragleave', 'drop']) drop.addEventListener(t, () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => { e.preventDefault(); add([...e.dataTransfer.files]); });
  startBtn.addEventListener('click', start);
  clearBtn.addEventListener('click', () => { staged = []; manifest = null; refresh(); });

  return h('section', { class: 'card upload', 'aria-labelledby': 'up-title' },
    h('h2', { id: 'up-title' }, 'New job'), input, drop, list,
    h('div', { class: 'row' }, h('label', { for: 'profile' }, 'Sensor profile '), profile, startBtn, clearBtn), warn, msg);
}

function jobRow(j, act) {
  const actions = [];
  if (active(j.status)) actions.push(h('button', { type: 'button', class: 'secondary', onclick: () => act('cancel', j) }, 'Cancel'));
  if (j.status === 'failed' || j.status === 'dismissed') actions.push(h('button', { type: 'button', onclick: () => act('retry', j) }, 'Retry'));
  if (j.status === 'successful') actions.push(h('a', { class: 'button', href: `#/jobs/${j.id}` }, 'Open result'));
  return h('li', { class: `job s-${j.status}`, dataset: { id: j.id, status: j.status } },
    h('div', { class: 'job-main' },
      badge(j.status),
      h('a', { href: `#/jobs/${j.id}`, class: 'job-id' }, j.id),
      h('span', { class: 'muted' }, when(j.created)),
      j.started ? h('span', { class: 'muted' }, duration(j.started, j.finished)) : null,
      j.attempts > 1 ? h('span', { class: 'muted' }, `attempt ${j.attempts}`) : null),
    stageBar(j),
    j.error ? h('p', { class: 'job-error' }, h('strong', {}, 'Error: '), j.error) : null,
    actions.length ? h('div', { class: 'actions' }, actions) : null);
}

export function jobsView(root, first) {
  // `first`: the poll that checked the token; later polls go with the kept token.
  const poller = new Poller('/v1/jobs?limit=50');
  if (first?.value) Object.assign(poller, { etag: first.etag, value: first.value });
  const list = h('ol', { class: 'jobs', id: 'jobs', 'aria-live': 'polite', 'aria-busy': 'true' });
  const status = h('p', { class: 'muted', id: 'list-status' }, 'Loading jobs…');
  let timer = 0;
  let stopped = false;

  async function act(what, j) {
    try {
      if (what === 'cancel') {
        await api(`/v1/jobs/${j.id}`, { method: 'DELETE' });
        toast(`Job ${j.id} cancelled`);
      } else {
        const n = await api(`/v1/jobs/${j.id}/retry`, { method: 'POST' });
        toast(`Job ${j.id} is running again as ${n.id}`);
      }
    } catch (e) {
      toast(`${what === 'cancel' ? 'Cancel' : 'Retry'} failed: ${e.message}`);
    }
    tick(true);
  }

  function render(page) {
    clear(list);
    list.setAttribute('aria-busy', 'false');
    const items = page.items || [];
    status.textContent = items.length ? `${items.length} job${items.length > 1 ? 's' : ''}, newest first${page.next_cursor ? ' (the 50 newest)' : ''}` : 'No jobs yet.';
    for (const j of items) list.append(jobRow(j, act));
    if (!performance.getEntriesByName('rt-jobs-listed').length) performance.mark('rt-jobs-listed');
  }

  async function tick(now = false) {
    clearTimeout(timer);
    if (stopped) return;
    try {
      if (!document.hidden || now) {
        const page = await poller.get();
        if (page) render(page);
      }
    } catch (e) {
      status.textContent = e.status === 401 ? 'Your token is no longer accepted: reload to sign in.' : `Cannot list jobs: ${e.message}`;
    }
    if (stopped) return;
    const busy = (poller.value?.items || []).some((j) => active(j.status));
    timer = setTimeout(tick, busy ? 700 : 4000);
  }

  root.append(
    h('h1', { class: 'visually-hidden' }, 'Jobs'),
    uploadPanel((job) => {
      // Shown at once from the POST's answer; the next poll brings the rest.
      if (!list.querySelector(`[data-id="${job.id}"]`)) list.prepend(jobRow(job, act));
      toast(`Job ${job.id} created`);
      setTimeout(() => tick(true), 300);
    }),
    h('section', { class: 'card', 'aria-labelledby': 'jobs-title' }, h('h2', { id: 'jobs-title' }, 'Jobs'), status, list));
  const onVis = () => { if (!document.hidden) tick(true); };
  document.addEventListener('visibilitychange', onVis);
  if (poller.value) {
    render(poller.value);
    timer = setTimeout(tick, 700);
  } else {
    tick(true);
  }
  return () => { stopped = true; clearTimeout(timer); document.removeEventListener('visibilitychange', onVis); };
}

