// The daemon's API as the page uses it: the bearer token (session storage, this tab only),
// JSON requests with problem+json errors, uploads with progress, ETag polling.
const KEY = 'roomtrace.token';

export class ApiError extends Error {
  constructor(status, problem) {
    super(problem?.detail || problem?.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

export const auth = {
  get token() { return sessionStorage.getItem(KEY) || ''; },
  set token(t) { t ? sessionStorage.setItem(KEY, t) : sessionStorage.removeItem(KEY); },
  required: false, // learnt from the first 401
  headers(extra = {}) {
    const t = this.token;
    return t ? { ...extra, Authorization: `Bearer ${t}` } : { ...extra };
  },
};

async function problemOf(res) {
  try { return await res.json(); } catch { return { title: res.statusText }; }
}

export async function api(path, { method = 'GET', body, headers = {}, token } = {}) {
  const h = token !== undefined ? (token ? { Authorization: `Bearer ${token}` } : {}) : auth.headers();
  Object.assign(h, headers);
  if (body !== undefined && !(body instanceof Blob)) {
    h['Content-Type'] = 'application/json';
    body = JSON.stringify(body);
  }
  const res = await fetch(path, { method, body, headers: h, cache: 'no-store' });
  if (res.status === 401) auth.required = true;
  if (!res.ok) throw new ApiError(res.status, await problemOf(res));
  return res.status === 204 ? null : res.json();
}

// A resource polled with If-None-Match: get() answers null while nothing changed (304).
export class Poller {
  // token: for a check before the token is kept; else the signed-in one.
  constructor(path, token) { this.path = path; this.etag = ''; this.value = null; this.token = token; }
  async get() {
    const extra = this.etag ? { 'If-None-Match': this.etag } : {};
    const headers = this.token !== undefined ? (this.token ? { ...extra, Authorization: `Bearer ${this.token}` } : extra) : auth.headers(extra);
    const res = await fetch(this.path, { headers, cache: 'no-store' });
    if (res.status === 304) return null;
    if (res.status === 401) auth.required = true;
    if (!res.ok) throw new ApiError(res.status, await problemOf(res));
    this.etag = res.headers.get('ETag') || '';
    this.value = await res.json();
    return this.value;
  }
}

// POST a file with progress (fetch reports no upload progress; XHR does).
// onProgress(sent, total, bytesPerSecond). Resolves with the JSON answer.
export function send(path, blob, contentType, onProgress, { signal } = {}) {
  return new Promise((resolve, reject) => {
    const x = new XMLHttpRequest();
    x.open('POST', path);
    for (const [k, v] of Object.entries(auth.headers({ 'Content-Type': contentType }))) x.setRequestHeader(k, v);
    const t0 = performance.now();
    x.upload.onprogress = (e) => {
      const s = (performance.now() - t0) / 1000;
      onProgress?.(e.loaded, e.lengthComputable ? e.total : blob.size, s > 0 ? e.loaded / s : 0);
    };
    x.onload = () => {
      let j = null;
      try { j = JSON.parse(x.responseText); } catch { /* not JSON */ }
      if (x.status === 401) auth.required = true;
      if (x.status >= 200 && x.status < 300) resolve(j);
      else reject(new ApiError(x.status, j || { title: x.statusText }));
    };
    x.onerror = () => reject(new ApiError(0, { title: 'Network error', detail: 'the upload was cut off' }));
    x.onabort = () => reject(new ApiError(0, { title: 'Cancelled', detail: 'upload cancelled' }));
    signal?.addEventListener('abort', () => x.abort());
    x.send(blob);
  });
}

// An artifact as a Blob (img and a[href] cannot send the Authorization header).
export async function artifact(href) {
  const res = await fetch(href, { headers: auth.headers() });
  if (!res.ok) throw new ApiError(res.status, await problemOf(res));
  return res;
}
