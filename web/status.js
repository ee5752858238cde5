// Job status as text, a symbol and a colour class (never colour alone).
const META = {
  accepted: { text: 'Accepted', sym: '○', hint: 'waiting for a worker' },
  running: { text: 'Running', sym: '▶', hint: '' },
  successful: { text: 'Successful', sym: '✓', hint: '' },
  failed: { text: 'Failed', sym: '✕', hint: '' },
  dismissed: { text: 'Dismissed', sym: '–', hint: 'cancelled or dismissed' },
};
import { h } from './dom.js';

export function badge(status) {
  const m = META[status] || { text: status, sym: '?' };
  return h('span', { class: `badge s-${status}`, title: m.hint || m.text }, h('span', { 'aria-hidden': 'true' }, m.sym), ` ${m.text}`);
}

export function stageBar(job) {
  const p = job.progress || {};
  const pct = Math.max(0, Math.min(100, Number(p.percent) || 0));
  if (job.status !== 'running') return null;
  return h('div', { class: 'stage' },
    h('span', { class: 'stage-name' }, p.stage ? `${p.stage}` : 'starting'),
    h('progress', { max: 100, value: pct.toFixed(0), 'aria-label': `stage ${p.stage || ''} ${pct.toFixed(0)} percent` }),
    h('span', { class: 'pct' }, `${pct.toFixed(0)} %`));
}

export const active = (s) => s === 'accepted' || s === 'running';
