// The dashboard's shell: sign-in, the hash router (#/, #/jobs/ID, #/api) and the views'
// lifetimes (each view returns a function that stops its polling and frees its GPU memory).
import { auth, ApiError, Poller } from './api.js';
import { h, clear } from './dom.js';
import { jobsView } from './jobs.js';
import { resultView } from './result.js';
import { apiView } from './apiref.js';

const main = document.getElementById('main');
let stop = null;

// The job list's first poll doubles as the check of the token (one round trip, not two).
let firstPoll = null;
async function probe(token) {
  const p = new Poller('/v1/jobs?limit=50', token);
  try {
    await p.get();
    firstPoll = p;
    return true;
  } catch (e) {
    if (e instanceof ApiError && e.status === 401) return false;
    throw e;
  }
}

function renderWho() {
  const who = clear(document.getElementById('who'));
  if (auth.token) {
    who.append(h('span', { class: 'muted' }, 'Signed in'), ' ',
      h('button', { type: 'button', class: 'link', onclick: () => { auth.token = ''; route(); } }, 'Sign out'));
  }
}

function signInView(root, message) {
  const input = h('input', { id: 'token', name: 'token', type: 'password', autocomplete: 'current-password', required: true,
    'aria-describedby': 'token-help token-error' });
  const err = h('p', { id: 'token-error', class: 'error', role: 'alert' }, message || '');
  const form = h('form', { class: 'card signin', 'aria-labelledby': 'signin-title' },
    h('h1', { id: 'signin-title' }, 'Sign in'),
    h('p', { id: 'token-help' }, 'This daemon has tokens configured. Enter your bearer token; it is kept in this tab only (session storage).'),
    h('label', { for: 'token' }, 'Token'), input,
    h('div', { class: 'row' }, h('button', { type: 'submit' }, 'Sign in')), err);
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    err.textContent = '';
    const t = input.value.trim();
    try {
      if (await probe(t)) {
        auth.token = t;
        route();
      } else {
        err.textContent = 'The daemon refused this token (401). Check it and try again.';
        input.select();
      }
    } catch (e) {
      err.textContent = `Cannot reach the daemon: ${e.message}`;
    }
  });
  root.append(form);
  input.focus();
  return () => {};
}

async function route() {
  if (stop) stop();
  stop = null;
  clear(main);
  const hash = location.hash.replace(/^#/, '') || '/';
  if (hash !== '/api') {
    let ok;
    try {
      ok = await probe(auth.token);
    } catch (e) {
      main.append(h('p', { class: 'error', role: 'alert' }, `Cannot reach the daemon: ${e.message}`));
      return;
    }
    if (!ok) {
      const had = !!auth.token;
      auth.token = '';
      renderWho();
      stop = signInView(main, had ? 'Your token is no longer accepted; sign in again.' : '');
      return;
    }
  }
  renderWho();
  const here = hash === '/api' ? '#/api' : '#/';
  document.querySelectorAll('nav a').forEach((a) => (a.getAttribute('href') === here ? a.setAttribute('aria-current', 'page') : a.removeAttribute('aria-current')));
  const m = hash.match(/^\/jobs\/([A-Za-z0-9_]+)$/);
  if (m) stop = resultView(main, m[1]);
  else if (hash === '/api') stop = apiView(main);
  else stop = jobsView(main, firstPoll);
}

window.addEventListener('hashchange', route);
route();
