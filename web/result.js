// A job's page (#/jobs/ID): its status while it runs; once successful the 3D view, the
// plan, each wall's label image with its openings, warnings, stage timings and downloads.
import { api, artifact, Poller, auth } from './api.js';
import { h, clear, bytes, when, duration } from './dom.js';
import { badge, stageBar, active } from './status.js';

const LEGEND = [['occupied', 'l-occupied'], ['occluded', 'l-occluded'], ['empty', 'l-empty'], ['opening', 'l-opening'], ['unobserved', 'l-unobserved'], ['not the surface', 'l-none']];

// Every surface of every room, once (a wall between two rooms may be listed by both).
export function surfacesOf(model) {
  const out = [];
  const seen = new Set();
  for (const room of Array.isArray(model?.rooms) ? model.rooms : []) {
    for (const s of Array.isArray(room?.surfaces) ? room.surfaces : []) {
      if (!s || seen.has(s.id)) continue;
      seen.add(s.id);
      out.push({ room, s });
    }
  }
  return out;
}

const num = (v, d = 2) => (typeof v === 'number' && Number.isFinite(v) ? v.toFixed(d) : '–');

function section(title, id, ...body) {
  return h('section', { class: 'card', 'aria-labelledby': id }, h('h2', { id }, title), ...body);
}

export function resultView(root, id) {
  const poller = new Poller(`/v1/jobs/${id}`);
  const urls = [];
  let timer = 0;
  let stopped = false;
  let viewer = null;
  const head = h('div', { class: 'job-head' });
  const body = h('div', { class: 'result' });
  root.append(h('p', {}, h('a', { href: '#/' }, '← All jobs')), head, body);

  async function blobUrl(href) {
    const res = await artifact(href);
    const u = URL.createObjectURL(await res.blob());
    urls.push(u);
    return u;
  }

  function renderHead(j) {
    clear(head).append(...[
      h('h1', {}, `Job ${j.id} `, badge(j.status)),
      h('p', { class: 'muted' }, `created ${when(j.created)}`, j.started ? ` · started ${when(j.started)}` : '',
        j.finished ? ` · finished ${when(j.finished)} (${duration(j.started || j.created, j.finished)})` : ''),
      stageBar(j),
      j.error ? h('p', { class: 'job-error', role: 'alert' }, h('strong', {}, 'Error: '), j.error) : null].filter(Boolean));
  }

  async function renderResult(j) {
    const arts = j.links?.artifacts || [];
    const byName = new Map(arts.map((a) => [a.name, a]));
    // three.js, model.glb and model.json are fetched at the same time.
    const viewerModule = import('./viewer.js');
    viewerModule.catch(() => {});
    const glbArt = byName.get('model.glb');
    const glbBuf = glbArt ? artifact(glbArt.href).then((r) => r.arrayBuffer()) : null;
    glbBuf?.catch(() => {});
    let model;
    try {
      model = await api(`/v1/jobs/${id}/results`);
    } catch (e) {
      body.append(h('p', { class: 'error', role: 'alert' }, `Cannot read model.json: ${e.message}`));
      return;
    }
    if (stopped) return;
    const stats = model.stats || {};

    // 3D view: three.js is loaded only here, not with the job list.
    const view = h('div', { class: 'viewer', id: 'viewer' }, h('p', { class: 'muted' }, 'Loading the 3D view…'));
    body.append(section('Model', 'model-title', view));
    viewerModule.then(async ({ Viewer }) => {
      if (stopped) return;
      viewer = new Viewer(view);
      const ply = byName.get('reconstructed.ply');
      await viewer.load(glbBuf ? () => glbBuf : null, ply ? () => artifact(ply.href) : null, ply?.bytes || 0);
    }).catch((e) => {
      clear(view).append(h('p', { class: 'error', role: 'alert' }, `The 3D view failed: ${e.message}`));
    });

    const plan = byName.get('plan.png');
    if (plan) {
      const img = h('img', { class: 'plan', alt: 'The storey from above: rooms, walls, doors, windows and scanner positions' });
      body.append(section('Plan', 'plan-title', img));
      blobUrl(plan.href).then((u) => { img.src = u; }).catch((e) => img.replaceWith(h('p', { class: 'error' }, `plan.png: ${e.message}`)));
    }

    const warnings = Array.isArray(model.warnings) ? model.warnings : [];
    body.append(section(`Warnings (${warnings.length})`, 'warn-title',
      warnings.length ? h('ul', { class: 'warnings' }, warnings.map((w) => h('li', {}, String(w)))) : h('p', { class: 'muted' }, 'None.')));

    const timings = Object.entries(stats.timings_s || {}).filter(([, v]) => typeof v === 'number');
    const total = timings.reduce((a, [, v]) => a + v, 0);
    const tbl = h('table', { class: 'timings' }, h('caption', { class: 'visually-hidden' }, 'Seconds per stage'),
      h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'stage'), h('th', { scope: 'col' }, 'seconds'), h('th', { scope: 'col' }, h('span', { class: 'visually-hidden' }, 'share')))),
      h('tbody', {}, timings.map(([k, v]) => {
        const bar = h('span', { class: 'bar' });
        bar.style.width = `${total > 0 ? (100 * v) / total : 0}%`;
        return h('tr', {}, h('th', { scope: 'row' }, k), h('td', { class: 'num' }, v.toFixed(2)), h('td', { class: 'barcell' }, bar));
      })),
      h('tfoot', {}, h('tr', {}, h('th', { scope: 'row' }, 'total'), h('td', { class: 'num' }, total.toFixed(2)), h('td'))));
    const facts = [['points in', stats.points_in], ['points used', stats.points_used], ['peak memory (MB)', stats.peak_rss_mb]]
      .filter(([, v]) => v !== undefined).map(([k, v]) => h('li', {}, `${k}: `, h('strong', {}, typeof v === 'number' ? v.toLocaleString() : String(v))));
    body.append(section('Stage timings', 'time-title', timings.length ? tbl : h('p', { class: 'muted' }, 'No timings in model.json.'), h('ul', { class: 'facts' }, facts)));

    const walls = surfacesOf(model).filter(({ s }) => s.kind === 'wall');
    const grid = h('div', { class: 'walls' });
    for (const { room, s } of walls) {
      const ops = Array.isArray(s.openings) ? s.openings : [];
      const fig = h('figure', { class: 'wall', dataset: { surface: s.id } });
      const cap = h('figcaption', {}, h('strong', {}, s.id), room?.name || room?.id ? ` · ${room.name || room.id}` : '',
        s.labels ? h('span', { class: 'muted' }, ' · ' + ['occupied', 'occluded', 'empty', 'opening', 'unobserved'].filter((k) => typeof s.labels[k] === 'number')
          .map((k) => `${k} ${num(100 * s.labels[k], 0)} %`).join(', ')) : '');
      fig.append(cap);
      const art = s.labels_image && byName.get(s.labels_image);
      if (art) {
        const img = h('img', { class: 'labels', alt: `occupancy labels of wall ${s.id}`, loading: 'lazy' });
        fig.append(img);
        blobUrl(art.href).then((u) => { img.src = u; }).catch((e) => img.replaceWith(h('p', { class: 'error' }, `${s.labels_image}: ${e.message}`)));
      }
      fig.append(ops.length ? h('table', { class: 'openings' },
        h('caption', {}, `${ops.length} opening${ops.length > 1 ? 's' : ''}`),
        h('thead', {}, h('tr', {}, ['id', 'kind', 'width × height (m)', 'sill (m)', 'confidence'].map((t) => h('th', { scope: 'col' }, t)))),
        h('tbody', {}, ops.map((o) => h('tr', {}, h('td', {}, o.id), h('td', {}, h('span', { class: `kind k-${o.kind}` }, o.kind)),
          h('td', { class: 'num' }, `${num(o.width)} × ${num(o.height)}`), h('td', { class: 'num' }, num(o.sill)),
          h('td', { class: 'num' }, typeof o.confidence === 'number' ? `${Math.round(o.confidence * 100)} %` : '–'))))) : h('p', { class: 'muted' }, 'No openings.'));
      grid.append(fig);
    }
    body.append(section(`Walls (${walls.length})`, 'walls-title',
      h('ul', { class: 'legend', 'aria-label': 'label colours' }, LEGEND.map(([t, c]) => h('li', {}, h('span', { class: `swatch ${c}`, 'aria-hidden': 'true' }), t))),
      walls.length ? grid : h('p', { class: 'muted' }, 'No walls in model.json.')));

    const dl = h('table', { class: 'downloads' },
      h('thead', {}, h('tr', {}, ['artifact', 'size', 'type'].map((t) => h('th', { scope: 'col' }, t)))),
      h('tbody', {}, arts.map((a) => h('tr', {},
        h('td', {}, h('a', { href: a.href, class: 'download', download: a.name.split('/').pop(), onclick: (e) => download(e, a) }, a.name)),
        h('td', { class: 'num' }, bytes(a.bytes)), h('td', { class: 'muted' }, a.content_type)))));
    body.append(section(`Downloads (${arts.length})`, 'dl-title', dl));
  }

  // With a token, a plain link would be a 401: fetch with the header and save the blob.
  async function download(e, a) {
    if (!auth.token) return;
    e.preventDefault();
    try {
      const u = await blobUrl(a.href);
      const link = h('a', { href: u, download: a.name.split('/').pop() });
      document.body.append(link);
      link.click();
      link.remove();
    } catch (err) {
      e.target.after(h('span', { class: 'error' }, ` ${err.message}`));
    }
  }

  async function tick() {
    if (stopped) return;
    try {
      const j = await poller.get();
      if (j) {
        renderHead(j);
        if (j.status === 'successful') return renderResult(j);
      }
      const cur = poller.value;
      if (cur && !active(cur.status)) return;
    } catch (e) {
      clear(head).append(h('h1', {}, `Job ${id}`), h('p', { class: 'error', role: 'alert' }, e.status === 404 ? 'No such job (or it belongs to another tenant).' : e.message));
      return;
    }
    timer = setTimeout(tick, 700);
  }
  tick();

  return () => {
    stopped = true;
    clearTimeout(timer);
    viewer?.dispose();
    for (const u of urls) URL.revokeObjectURL(u);
  };
}
