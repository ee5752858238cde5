// The 3D view on a large storey: the office's model 20 times over (a 5 x 4 grid of rooms)
// and 3 million points (the office's reconstructed cloud, 150 000 of its points per room),
// in headless Chromium. Prints load time, points drawn and milliseconds per frame.
//   NODE_PATH=tools/node_modules ROOMTRACE_BIN=build/bin/roomtrace node tests/bench/bench_dashboard.cjs
'use strict';
const { spawn, execFileSync } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');
const { chromium } = require('playwright-core');

const BIN = process.env.ROOMTRACE_BIN || path.resolve(__dirname, '../../build/bin/roomtrace');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'roomtrace-bench-dashboard-'));

async function main() {
  const office = path.join(tmp, 'office');
  execFileSync(BIN, ['synth', '--preset', 'office', '--seed', '6', '-o', office], { stdio: 'ignore' });
  const d = spawn(BIN, ['serve', '--listen', '127.0.0.1:0', '--data', path.join(tmp, 'data')], { stdio: ['ignore', 'ignore', 'pipe'] });
  const url = await new Promise((resolve) => {
    let log = '';
    d.stderr.on('data', (c) => { log += c; const m = /listening on (http:\/\/[0-9.:]+)/.exec(log); if (m) resolve(m[1]); });
  });
  const b = await chromium.launch({ executablePath: '/usr/bin/chromium', args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader', '--use-angle=swiftshader'] });
  try {
    // One office job through the API, then everything else in the page.
    const up = await (await fetch(`${url}/v1/uploads`, { method: 'POST', headers: { 'Content-Type': 'application/octet-stream' }, body: fs.readFileSync(path.join(office, 'scan_000.ply')) })).json();
    const origin = JSON.parse(fs.readFileSync(path.join(office, 'scans.json'))).scans[0].origin;
    let job = await (await fetch(`${url}/v1/jobs`, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ scans: [{ upload: up.id, format: 'ply', origin }] }) })).json();
    while (job.status !== 'successful' && job.status !== 'failed') {
      await new Promise((r) => setTimeout(r, 500));
      job = await (await fetch(`${url}/v1/jobs/${job.id}`)).json();
    }
    if (job.status !== 'successful') throw new Error(job.error);
    const page = await (await b.newContext({ viewport: { width: 1280, height: 800 } })).newPage();
    await page.goto(`${url}/#/api`);
    const r = await page.evaluate(async (id) => {
      const { Viewer, POINT_BUDGET } = await import('/ui/viewer.js');
      const { parsePly } = await import('/ui/ply.js');
      const arts = Object.fromEntries((await (await fetch(`/v1/jobs/${id}`)).json()).links.artifacts.map((a) => [a.name, a.href]));
      const glb = await (await fetch(arts['model.glb'])).arrayBuffer();
      const one = parsePly(await (await fetch(arts['reconstructed.ply'])).arrayBuffer(), { budget: 150000 });
      // 20 rooms 8 m apart: a binary PLY of x y z (float) label source (int).
      const rooms = 20, n = one.kept * rooms;
      const head = `ply\nformat binary_little_endian 1.0\nelement vertex ${n}\nproperty float x\nproperty float y\nproperty float z\nproperty int label\nproperty int source\nend_header\n`;
      const hb = new TextEncoder().encode(head);
      const buf = new ArrayBuffer(hb.length + 20 * n);
      new Uint8Array(buf).set(hb);
      const dv = new DataView(buf, hb.length);
      for (let k = 0, o = 0; k < rooms; k++) {
        const dx = (k % 5) * 8, dy = Math.floor(k / 5) * 8;
        for (let i = 0; i < one.kept; i++, o += 20) {
          dv.setFloat32(o, one.xyz[3 * i] + dx, true); dv.setFloat32(o + 4, one.xyz[3 * i + 1] + dy, true); dv.setFloat32(o + 8, one.xyz[3 * i + 2], true);
          dv.setInt32(o + 12, one.attributes.label?.[i] ?? 2, true); dv.setInt32(o + 16, one.attributes.source?.[i] ?? 0, true);
        }
      }
      const div = document.createElement('div');
      div.className = 'viewer';
      document.querySelector('main').prepend(div);
      const v = new Viewer(div);
      const t0 = performance.now();
      await v.load(async () => glb, async () => new Response(buf), buf.byteLength);
      // The other 19 rooms: copies of every surface and opening, same layers.
      for (const g of Object.values(v.groups)) {
        const src = [...g.children];
        for (let k = 1; k < rooms; k++) for (const c of src) { const m = c.clone(); m.position.x += (k % 5) * 8; m.position.z -= Math.floor(k / 5) * 8; g.add(m); }
      }
      v.groups.ceiling.visible = false;
      v.points.visible = true;
      v.frame();
      const load = performance.now() - t0;
      const gl = v.renderer.getContext();
      const px = new Uint8Array(4);
      const frames = (k) => {
        const times = [];
        for (let f = 0; f < k; f++) {
          v.camera.position.applyAxisAngle({ x: 0, y: 1, z: 0, isVector3: true }, 0.05);
          v.camera.lookAt(v.controls.target);
          const t = performance.now();
          v.renderer.render(v.scene, v.camera);
          gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); // waits for the frame
          times.push(performance.now() - t);
        }
        times.sort((a, b) => a - b);
        return +times[Math.floor(k / 2)].toFixed(1);
      };
      const ms = {};
      v.points.visible = false;
      ms.surfaces_only = frames(7);
      v.points.visible = true;
      v.points.geometry.setDrawRange(0, Infinity);
      v.restPoints = Infinity;
      ms.all_points_at_rest = frames(3);
      // What the view settles on at rest by itself.
      v.restPoints = 250000;
      for (let f = 0; f < 8; f++) { v.render(); await new Promise((r) => setTimeout(r, 300)); }
      ms.rest_frame_settled = +v.lastRestMs.toFixed(1);
      ms.rest_points_settled = Number(div.dataset.drawn);
      // A drag: camera moves reported as the controls do, one per animation frame.
      const costs = [];
      for (let f = 0; f < 40; f++) {
        v.camera.position.applyAxisAngle({ x: 0, y: 1, z: 0, isVector3: true }, 0.03);
        v.camera.lookAt(v.controls.target);
        v.controls.dispatchEvent({ type: 'change' });
        await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));
        costs.push([v.lastMovingMs, v.movingPoints]);
      }
      const tail = costs.slice(-10).map((c) => c[0]).sort((a, b) => a - b);
      ms.moving_frame_after_adapting = +tail[5].toFixed(1);
      ms.moving_points_after_adapting = costs.at(-1)[1];
      ms.first_moving_frames = costs.slice(0, 4).map((c) => Math.round(c[0]));
      let meshes = 0;
      v.scene.traverse((o) => { if (o.isMesh) meshes++; });
      return { rooms, points_in_file: n, points_drawn: v.points.geometry.attributes.position.count, budget: POINT_BUDGET, meshes,
        load_ms: Math.round(load), frame_ms_median: ms,
        canvas: [v.renderer.domElement.width, v.renderer.domElement.height], gl: gl.getParameter(gl.VERSION) };
    }, job.id);
    console.log(JSON.stringify(r));
  } finally {
    await b.close();
    d.kill('SIGTERM');
    fs.rmSync(tmp, { recursive: true, force: true });
  }
}
main().catch((e) => { console.error(e); process.exit(1); });
