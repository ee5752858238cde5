// The API reference (#/api), built from the daemon's own /openapi.json.
import { h, clear } from './dom.js';

const VERBS = ['get', 'post', 'put', 'patch', 'delete'];

function refName(ref) {
  return typeof ref === 'string' ? ref.replace('#/components/', '') : '';
}

function resolve(doc, obj) {
  let o = obj;
  for (let i = 0; o && o.$ref && i < 10; i++) {
    const path = o.$ref.replace(/^#\//, '').split('/');
    o = path.reduce((a, k) => (a ? a[k] : undefined), doc);
  }
  return o || obj;
}

function schemaText(s) {
  if (!s) return '';
  if (s.$ref) return refName(s.$ref);
  if (s.type === 'array' && s.items) return `array of ${schemaText(s.items)}`;
  if (s.enum) return s.enum.join(' | ');
  return Array.isArray(s.type) ? s.type.join(' | ') : s.type || 'object';
}

function operation(doc, path, verb, op, shared) {
  const params = [...(shared || []), ...(op.parameters || [])].map((p) => resolve(doc, p));
  const anchor = `op-${op.operationId || `${verb}-${path}`}`;
  const el = h('article', { class: 'op', id: anchor, tabindex: -1 },
    h('h3', {}, h('span', { class: `verb v-${verb}` }, verb.toUpperCase()), ' ', h('code', {}, path)),
    op.summary ? h('p', {}, op.summary) : null,
    Array.isArray(op.security) && op.security.length === 0 ? h('p', { class: 'muted' }, 'No token needed.') : null);
  if (params.length) {
    el.append(h('table', {}, h('caption', {}, 'Parameters'),
      h('thead', {}, h('tr', {}, ['name', 'in', 'type', 'required', 'description'].map((t) => h('th', { scope: 'col' }, t)))),
      h('tbody', {}, params.map((p) => h('tr', {}, h('td', {}, h('code', {}, p.name)), h('td', {}, p.in), h('td', {}, schemaText(p.schema)),
        h('td', {}, p.required ? 'yes' : 'no'), h('td', {}, p.description || ''))))));
  }
  if (op.requestBody) {
    const rb = resolve(doc, op.requestBody);
    el.append(h('p', {}, h('strong', {}, 'Body: '), Object.entries(rb.content || {}).map(([ct, c], i) => [i ? ', ' : '', h('code', {}, ct), ` (${schemaText(c.schema)})`])));
  }
  el.append(h('table', {}, h('caption', {}, 'Responses'),
    h('tbody', {}, Object.entries(op.responses || {}).map(([code, r0]) => {
      const r = resolve(doc, r0);
      const cts = Object.entries(r.content || {}).map(([ct, c]) => `${ct}${c.schema ? ` (${schemaText(c.schema)})` : ''}`);
      return h('tr', {}, h('th', { scope: 'row' }, code), h('td', {}, r.description || ''), h('td', { class: 'muted' }, cts.join(', ')));
    }))));
  return { el, anchor, label: `${verb.toUpperCase()} ${path}` };
}

export function apiView(root) {
  const box = h('div', { class: 'api' }, h('p', { class: 'muted' }, 'Loading /openapi.json…'));
  root.append(box);
  let stopped = false;
  fetch('/openapi.json', { cache: 'no-cache' }).then((r) => r.json()).then((doc) => {
    if (stopped) return;
    clear(box);
    const toc = h('ul', { class: 'toc' });
    const ops = h('div', {});
    for (const [path, item] of Object.entries(doc.paths || {})) {
      for (const verb of VERBS) {
        if (!item[verb]) continue;
        const o = operation(doc, path, verb, item[verb], item.parameters);
        ops.append(o.el);
        toc.append(h('li', {}, h('a', { href: `#/api`, dataset: { target: o.anchor }, onclick: (e) => { e.preventDefault(); document.getElementById(o.anchor)?.scrollIntoView(); document.getElementById(o.anchor)?.focus?.(); } }, o.label)));
      }
    }
    const schemas = Object.entries(doc.components?.schemas || {}).map(([name, s]) =>
      h('details', { class: 'schema', id: `schema-${name}` }, h('summary', {}, name), h('pre', {}, JSON.stringify(s, null, 2))));
    box.append(
      h('h1', {}, `${doc.info?.title || 'API'} ${doc.info?.version || ''}`.trim(), h('span', { class: 'muted' }, ` · OpenAPI ${doc.openapi}`)),
      h('p', {}, doc.info?.description || ''),
      h('p', {}, 'The machine-readable document: ', h('a', { href: '/openapi.json' }, '/openapi.json'),
        '; the JSON Schemas it bundles are also served alone under ', h('code', {}, '/schemas/'), ' (for example ', h('a', { href: '/schemas/model.schema.json' }, 'model.schema.json'), ').'),
      h('nav', { 'aria-label': 'Operations' }, toc), ops,
      h('section', { 'aria-labelledby': 'schemas-title' }, h('h2', { id: 'schemas-title' }, 'Schemas'), schemas));
  }).catch((e) => { clear(box).append(h('p', { class: 'error', role: 'alert' }, `Cannot load /openapi.json: ${e.message}`)); });
  return () => { stopped = true; };
}
