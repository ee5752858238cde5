// Reads the vertices of a PLY (binary little/big endian or ASCII) and keeps a random subset
// of at most `budget` points: each point is kept when a hash of its index falls under
// budget / count, so the subset is spread evenly over the cloud whatever order the file
// is in (a fixed stride can alias with the row order of gridded, reconstructed points).
const SIZES = { char: 1, int8: 1, uchar: 1, uint8: 1, short: 2, int16: 2, ushort: 2, uint16: 2, int: 4, int32: 4, uint: 4, uint32: 4, float: 4, float32: 4, double: 8, float64: 8 };
const GETTERS = { char: 'getInt8', int8: 'getInt8', uchar: 'getUint8', uint8: 'getUint8', short: 'getInt16', int16: 'getInt16', ushort: 'getUint16', uint16: 'getUint16',
  int: 'getInt32', int32: 'getInt32', uint: 'getUint32', uint32: 'getUint32', float: 'getFloat32', float32: 'getFloat32', double: 'getFloat64', float64: 'getFloat64' };

function hash32(i) {
  let x = (i + 0x9e3779b9) | 0;
  x = Math.imul(x ^ (x >>> 16), 0x85ebca6b);
  x = Math.imul(x ^ (x >>> 13), 0xc2b2ae35);
  return (x ^ (x >>> 16)) >>> 0;
}

export function parsePly(buffer, { budget = 1_000_000, attributes = ['label', 'source'] } = {}) {
  const bytes = new Uint8Array(buffer);
  const probe = new TextDecoder('latin1').decode(bytes.subarray(0, Math.min(bytes.length, 64 * 1024)));
  const end = probe.indexOf('end_header');
  if (!probe.startsWith('ply') || end < 0) throw new Error('not a PLY file');
  let bodyAt = end + 'end_header'.length;
  if (probe[bodyAt] === '\r') bodyAt++;
  bodyAt++;
  const lines = probe.slice(0, end).split(/\r?\n/);
  let format = '';
  let count = 0;
  const props = [];
  let inVertex = false;
  let first = true;
  for (const line of lines) {
    const w = line.trim().split(/\s+/);
    if (w[0] === 'format') format = w[1];
    else if (w[0] === 'element') {
      if (!first && !inVertex) continue;
      inVertex = w[1] === 'vertex' && first;
      if (inVertex) count = Number(w[2]);
      else if (first) throw new Error('the first element is not "vertex"');
      first = false;
    } else if (w[0] === 'property' && inVertex) {
      if (w[1] === 'list') throw new Error('list properties on vertices are not supported');
      if (!SIZES[w[1]]) throw new Error(`unknown property type ${w[1]}`);
      props.push({ type: w[1], name: w[2] });
    }
  }
  const idx = (n) => props.findIndex((p) => p.name === n);
  const ix = idx('x'), iy = idx('y'), iz = idx('z');
  if (ix < 0 || iy < 0 || iz < 0) throw new Error('no x, y, z');
  const keepAll = count <= budget;
  const threshold = keepAll ? 0xffffffff : Math.floor((budget / count) * 0xffffffff);
  const cap = keepAll ? count : Math.min(count, Math.ceil(budget * 1.05) + 1024);
  const xyz = new Float64Array(cap * 3);
  const extra = Object.fromEntries(attributes.filter((a) => idx(a) >= 0).map((a) => [a, new Int32Array(cap)]));
  let kept = 0;
  if (format === 'ascii') {
    const text = new TextDecoder('latin1').decode(bytes.subarray(bodyAt));
    let pos = 0;
    for (let i = 0; i < count && kept < cap; i++) {
      let nl = text.indexOf('\n', pos);
      if (nl < 0) nl = text.length;
      if (keepAll || hash32(i) <= threshold) {
        const v = text.slice(pos, nl).trim().split(/\s+/).map(Number);
        xyz[3 * kept] = v[ix], xyz[3 * kept + 1] = v[iy], xyz[3 * kept + 2] = v[iz];
        for (const a in extra) extra[a][kept] = v[idx(a)];
        kept++;
      }
      pos = nl + 1;
    }
  } else {
    const little = format === 'binary_little_endian';
    if (!little && format !== 'binary_big_endian') throw new Error(`unknown PLY format ${format}`);
    const offs = [];
    let stride = 0;
    for (const p of props) offs.push(stride), (stride += SIZES[p.type]);
    if (bodyAt + stride * count > bytes.length) throw new Error('the file is shorter than its header says');
    const dv = new DataView(buffer, bytes.byteOffset + bodyAt);
    const get = (p) => DataView.prototype[GETTERS[props[p].type]];
    const gx = get(ix), gy = get(iy), gz = get(iz);
    const ex = Object.keys(extra).map((a) => [extra[a], get(idx(a)), offs[idx(a)]]);
    for (let i = 0; i < count && kept < cap; i++) {
      if (!keepAll && hash32(i) > threshold) continue;
      const o = i * stride;
      xyz[3 * kept] = gx.call(dv, o + offs[ix], little);
      xyz[3 * kept + 1] = gy.call(dv, o + offs[iy], little);
      xyz[3 * kept + 2] = gz.call(dv, o + offs[iz], little);
      for (const [arr, g, off] of ex) arr[kept] = g.call(dv, o + off, little);
      kept++;
    }
  }
  // Shuffled, so that any prefix is an even subset too (the view draws a prefix while the
  // camera moves).
  let seed = 12345;
  const ex = Object.values(extra);
  for (let i = kept - 1; i > 0; i--) {
    seed = (Math.imul(seed, 1664525) + 1013904223) >>> 0;
    const j = seed % (i + 1);
    for (let c = 0; c < 3; c++) { const t = xyz[3 * i + c]; xyz[3 * i + c] = xyz[3 * j + c]; xyz[3 * j + c] = t; }
    for (const a of ex) { const t = a[i]; a[i] = a[j]; a[j] = t; }
  }
  const out = { count, kept, xyz: xyz.subarray(0, 3 * kept), attributes: {} };
  for (const a in extra) out.attributes[a] = extra[a].subarray(0, kept);
  return out;
}
