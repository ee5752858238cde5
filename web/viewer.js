// The 3D view: model.glb (one node per surface and opening, kind and ids in extras, which
// GLTFLoader puts in userData) coloured by kind, and reconstructed.ply as points coloured
// by label or by source. Frames are drawn on demand (a camera move, a toggle), not in a
// loop, so an idle view costs nothing and a big one stays responsive.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { parsePly } from './ply.js';
import { h, clear, bytes } from './dom.js';

export const KIND_COLOURS = { wall: 0xe0c9a0, floor: 0x7d9b76, ceiling: 0xd8d8d8, window: 0x2f8fff, door: 0xc0392b };
const LABEL_COLOURS = [0x7d9b76, 0xb0b0b0, 0xe0c9a0]; // reconstructed.ply label: 0 floor, 1 ceiling, 2 wall
const SOURCE_COLOURS = [0x3b6ea8, 0xff7f0e]; // 0 measured, 1 reconstructed
const LAYERS = [['wall', 'Walls'], ['floor', 'Floors'], ['ceiling', 'Ceilings'], ['window', 'Windows'], ['door', 'Doors']];
// Points drawn at most: enough to read a storey, few enough for a laptop GPU (README).
export const POINT_BUDGET = 1_000_000;
// While the camera moves only a prefix of the (shuffled) points is drawn, sized so a frame
// takes about FRAME_MS; the whole cloud is drawn again once it rests.
// At rest the cloud is drawn in growing prefixes while a frame stays under REST_MS (a slow,
// software-rendered browser settles on fewer points instead of freezing for seconds).
const FRAME_MS = 40, MIN_MOVING_POINTS = 20_000, REST_MS = 250, FIRST_REST_POINTS = 250_000;

export class Viewer {
  constructor(container) {
    this.container = clear(container);
    this.groups = Object.fromEntries(LAYERS.map(([k]) => [k, new THREE.Group()]));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x1b2631);
    for (const g of Object.values(this.groups)) this.scene.add(g);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x556070, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.4);
    sun.position.set(0.4, 1, 0.6);
    this.scene.add(sun);
    this.camera = new THREE.PerspectiveCamera(50, 1, 0.05, 2000);
    const canvasBox = h('div', { class: 'canvas-box' });
    this.info = h('p', { class: 'muted view-info', 'aria-live': 'polite' }, 'Loading model.glb…');
    this.controlsBar = h('fieldset', { class: 'layers' }, h('legend', {}, 'Layers'));
    container.append(canvasBox, this.controlsBar, this.info);
    try {
      // preserveDrawingBuffer: the canvas can be read back (the browser test looks at it).
      this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    } catch (e) {
      this.info.textContent = `No WebGL in this browser: ${e.message}. The downloads below still work.`;
      this.failed = true;
      return;
    }
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    const canvas = this.renderer.domElement;
    canvas.setAttribute('tabindex', '0');
    canvas.setAttribute('aria-label', '3D view of the model: drag to orbit, scroll to zoom, arrow keys to pan');
    canvas.id = 'view3d';
    canvasBox.append(canvas);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.listenToKeyEvents(canvas);
    this.controls.addEventListener('change', () => {
      this.moving = true;
      clearTimeout(this.rest);
      this.rest = setTimeout(() => { this.moving = false; this.render(); }, 150);
      this.render();
    });
    this.resize = new ResizeObserver(() => this.fit());
    this.resize.observe(canvasBox);
    this.canvasBox = canvasBox;
    canvas.addEventListener('click', (e) => this.pick(e));
  }

  fit() {
    if (!this.renderer) return;
    const w = Math.max(200, this.canvasBox.clientWidth);
    const hgt = Math.max(240, Math.round(Math.min(w * 0.6, window.innerHeight * 0.7)));
    this.renderer.setSize(w, hgt, true);
    this.camera.aspect = w / hgt;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  render() {
    if (!this.renderer || this.pending) return;
    this.pending = requestAnimationFrame(() => {
      this.pending = 0;
      const pts = this.points?.visible ? this.points : null;
      const n = pts ? pts.geometry.attributes.position.count : 0;
      const drawn = pts ? Math.min(n, this.moving ? Math.min(this.movingPoints, this.restPoints) : this.restPoints) : 0;
      if (pts) pts.geometry.setDrawRange(0, drawn);
      const t0 = performance.now();
      this.renderer.render(this.scene, this.camera);
      if (pts) {
        // What the frame cost, GPU included (a one-pixel read waits for it).
        const gl = this.renderer.getContext();
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, this.pixel);
        const dt = performance.now() - t0;
        if (this.moving) {
          if (dt > FRAME_MS * 1.5) this.movingPoints = Math.max(MIN_MOVING_POINTS, Math.floor(drawn * Math.max(0.2, FRAME_MS / dt)));
          else if (dt < FRAME_MS * 0.6) this.movingPoints = Math.min(n, Math.ceil(drawn * 1.25));
          this.lastMovingMs = dt;
        } else {
          if (dt > REST_MS) this.restPoints = Math.max(MIN_MOVING_POINTS, Math.floor(drawn * REST_MS / dt));
          else if (drawn < n && dt < REST_MS / 2) {
            this.restPoints = Math.min(n, drawn * 2);
            setTimeout(() => this.render(), 0);
          }
          this.lastRestMs = dt;
        }
        this.container.dataset.drawn = String(drawn);
        if (this.drawnNote) this.drawnNote.textContent = drawn < n ? ` Drawing ${drawn.toLocaleString()} of them at rest (this browser draws slowly).` : '';
      }
      this.container.dataset.frames = String((Number(this.container.dataset.frames) || 0) + 1);
    });
  }

  toggle(label, id, checked, onChange) {
    const box = h('input', { type: 'checkbox', id, checked });
    box.addEventListener('change', () => { onChange(box.checked); this.render(); });
    this.controlsBar.append(h('label', { class: 'inline', for: id }, box, ` ${label}`));
    return box;
  }

  async load(getGlb, getPly, plyBytes) {
    if (this.failed) return;
    let mesh = 0, openings = 0;
    if (getGlb) {
      const buf = await getGlb();
      const gltf = await new GLTFLoader().parseAsync(buf, '');
      const root = gltf.scene;
      // The GLB's root carries the origin offset; drop it so coordinates stay small (float
      // precision) and put the points in the same frame.
      const top = root.getObjectByName('roomtrace') || root.children[0];
      const off = top?.userData?.origin_offset;
      this.offset = Array.isArray(off) ? off : [0, 0, 0];
      top?.position.set(0, 0, 0);
      root.updateMatrixWorld(true);
      const meshes = [];
      root.traverse((o) => { if (o.isMesh) meshes.push(o); });
      for (const o of meshes) {
        const kind = o.userData?.kind || o.parent?.userData?.kind || 'wall';
        const g = this.groups[kind] || this.groups.wall;
        const opening = kind === 'window' || kind === 'door';
        o.material = new THREE.MeshLambertMaterial({ color: KIND_COLOURS[kind] ?? KIND_COLOURS.wall, side: THREE.DoubleSide,
          transparent: kind === 'window', opacity: kind === 'window' ? 0.6 : 1,
          polygonOffset: opening, polygonOffsetFactor: -1, polygonOffsetUnits: -1 });
        o.userData.kind = kind;
        // Re-parent into its layer's group, keeping where it is in the world.
        o.matrixWorld.decompose(o.position, o.quaternion, o.scale);
        o.removeFromParent();
        g.add(o);
        if (opening) {
          o.add(new THREE.LineSegments(new THREE.EdgesGeometry(o.geometry), new THREE.LineBasicMaterial({ color: kind === 'window' ? 0x9fd0ff : 0xffb0a0 })));
          openings++;
        } else {
          mesh++;
        }
      }
      // Ceilings start hidden: the view looks into the rooms from above.
      for (const [k, label] of LAYERS) {
        const n = this.groups[k].children.filter((c) => c.isMesh).length;
        this.groups[k].visible = k !== 'ceiling';
        this.toggle(`${label} (${n})`, `layer-${k}`, k !== 'ceiling', (on) => { this.groups[k].visible = on; });
      }
      this.frame();
      requestAnimationFrame(() => requestAnimationFrame(() => performance.mark('rt-model-drawn')));
    }
    this.container.dataset.state = 'model';
    this.info.textContent = `${mesh} surfaces, ${openings} openings. Drag to orbit, scroll to zoom, arrow keys pan (focus the view first).`;
    this.controlsBar.append(h('button', { type: 'button', class: 'secondary', onclick: () => this.frame() }, 'Reset view'));
    if (getPly) await this.loadCloud(getPly, plyBytes);
    this.container.dataset.state = 'ready';
  }

  async loadCloud(getPly, plyBytes) {
    const status = h('span', {}, ` Loading reconstructed.ply (${bytes(plyBytes)})…`);
    this.info.append(status);
    let cloud;
    try {
      const res = await getPly();
      cloud = parsePly(await res.arrayBuffer(), { budget: POINT_BUDGET });
    } catch (e) {
      status.textContent = ` The point cloud could not be read: ${e.message}`;
      return;
    }
    const n = cloud.kept;
    const pos = new Float32Array(3 * n);
    const [ox, oy, oz] = this.offset || [0, 0, 0];
    for (let i = 0; i < n; i++) {
      // z up (model) -> y up (glTF, three.js): (x, y, z) -> (x, z, -y), relative to the offset.
      const x = cloud.xyz[3 * i] - ox, y = cloud.xyz[3 * i + 1] - oy, z = cloud.xyz[3 * i + 2] - oz;
      pos[3 * i] = x, pos[3 * i + 1] = z, pos[3 * i + 2] = -y;
    }
    const paint = (values, palette, fallback) => {
      const c = new Float32Array(3 * n);
      const cols = palette.map((p) => new THREE.Color(p));
      const other = new THREE.Color(fallback);
      for (let i = 0; i < n; i++) {
        const col = values ? cols[values[i]] || other : other;
        c[3 * i] = col.r, c[3 * i + 1] = col.g, c[3 * i + 2] = col.b;
      }
      return new THREE.BufferAttribute(c, 3);
    };
    const geo = new THREE.BufferGeometry();
    geo.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    const byLabel = paint(cloud.attributes.label, LABEL_COLOURS, 0x9467bd);
    const bySource = paint(cloud.attributes.source, SOURCE_COLOURS, 0x9467bd);
    geo.setAttribute('color', byLabel);
    this.points = new THREE.Points(geo, new THREE.PointsMaterial({ size: 2, sizeAttenuation: false, vertexColors: true }));
    this.points.visible = false;
    this.movingPoints = n;
    this.restPoints = Math.min(n, FIRST_REST_POINTS);
    this.pixel = new Uint8Array(4);
    this.scene.add(this.points);
    this.container.dataset.points = String(n);
    this.toggle(`Point cloud (${n.toLocaleString()}${n < cloud.count ? ` of ${cloud.count.toLocaleString()}` : ''})`, 'layer-points', false, (on) => { this.points.visible = on; });
    const mode = h('select', { id: 'point-colour', 'aria-label': 'colour the points by' },
      h('option', { value: 'label' }, 'by label (floor, ceiling, wall)'), h('option', { value: 'source' }, 'by source (measured, reconstructed)'));
    mode.addEventListener('change', () => { geo.setAttribute('color', mode.value === 'source' ? bySource : byLabel); this.render(); });
    this.controlsBar.append(h('label', { class: 'inline', for: 'point-colour' }, 'Points ', mode));
    status.textContent = n < cloud.count
      ? ` Cloud: ${n.toLocaleString()} of ${cloud.count.toLocaleString()} points shown (an even random subset).`
      : ` Cloud: ${n.toLocaleString()} points.`;
    this.drawnNote = h('span');
    this.info.append(this.drawnNote);
    this.render();
  }

  frame() {
    const box = new THREE.Box3();
    for (const g of Object.values(this.groups)) box.expandByObject(g);
    if (box.isEmpty()) box.set(new THREE.Vector3(-1, -1, -1), new THREE.Vector3(1, 1, 1));
    const c = box.getCenter(new THREE.Vector3());
    const r = Math.max(0.5, box.getSize(new THREE.Vector3()).length() / 2);
    this.camera.near = r / 100, this.camera.far = r * 50;
    this.camera.position.set(c.x + r * 0.9, c.y + r * 1.1, c.z + r * 1.2);
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(c);
    this.controls.update();
    this.fit();
  }

  pick(e) {
    const rect = this.renderer.domElement.getBoundingClientRect();
    const p = new THREE.Vector2(((e.clientX - rect.left) / rect.width) * 2 - 1, -((e.clientY - rect.top) / rect.height) * 2 + 1);
    const ray = new THREE.Raycaster();
    ray.setFromCamera(p, this.camera);
    const hit = ray.intersectObjects(Object.values(this.groups).filter((g) => g.visible), true).find((x) => x.object.isMesh);
    if (!hit) return;
    const u = hit.object.userData || {};
    const parts = [u.id || hit.object.name, u.kind, u.room ? `room ${u.room}` : '', u.width ? `${Number(u.width).toFixed(2)} × ${Number(u.height).toFixed(2)} m` : ''];
    this.info.textContent = parts.filter(Boolean).join(' · ');
  }

  dispose() {
    this.resize?.disconnect();
    clearTimeout(this.rest);
    if (this.pending) cancelAnimationFrame(this.pending);
    this.controls?.dispose();
    this.scene.traverse((o) => { o.geometry?.dispose(); o.material?.dispose?.(); });
    this.renderer?.dispose();
    this.renderer?.forceContextLoss();
  }
}
