// 3-D playback of the markers as a stick figure (three.js), following the subject. A click on a
// point picks its marker; the selected marker is drawn larger, with its label beside it.
import * as THREE from "three";

const TO_SCENE = { // lab axes to three.js's (y up), keeping the frame right-handed
  x: ([a, b, c]) => [b, a, -c],
  y: ([a, b, c]) => [a, b, c],
  z: ([a, b, c]) => [a, c, -b],
};
const COLOURS = { measured: [0.04, 0.34, 0.82], filled: [0.89, 0.45, 0], unlabelled: [0.5, 0.5, 0.5] };
const PICK_PIXELS = 14; // a click this close to a point picks it

export class Playback {
  /**
   * `tag`: the element that shows the selected marker's label over the canvas. `onFrame(f)` is
   * called whenever the shown frame changes, `onPick(label)` when a click lands on a point.
   */
  constructor(canvas, tag, links, verticalAxis, { onFrame, onPick }) {
    Object.assign(this, { canvas, tag, onFrame, linkLabels: links, turn: TO_SCENE[verticalAxis] });
    this.speed = 1;
    this.time = 0;
    this.frame = 0;
    this.playing = false;
    this.selected = -1;
    this.camera = new THREE.PerspectiveCamera(40, canvas.clientWidth / canvas.clientHeight, 10, 50000);
    canvas.addEventListener("click", (event) => {
      const label = this.pick(event.clientX, event.clientY);
      if (label !== null) onPick(label);
    });
    try {
      this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
    } catch {
      this.canvas = Object.assign(document.createElement("p"), {
        className: "error", textContent: "The 3-D view needs WebGL, which this browser does not offer." });
      canvas.replaceWith(this.canvas);
      return;
    }
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setSize(canvas.clientWidth, canvas.clientHeight, false);
    this.renderer.setClearColor(0xf4f6f8);
    this.scene = new THREE.Scene();
    const dots = (size, colours) => new THREE.Points(new THREE.BufferGeometry(),
      new THREE.PointsMaterial({ size, sizeAttenuation: false, vertexColors: colours, color: colours ? 0xffffff : 0xd81b60 }));
    this.points = dots(7, true);
    this.highlight = dots(15, false);
    this.sticks = new THREE.LineSegments(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0x102a43 }));
    this.scene.add(this.highlight, this.points, this.sticks);
  }

  /** Show a revision's trajectories (`{labels, rate, frames, positions, filled}`). */
  setData(trajectories) {
    this.rate = trajectories.rate;
    this.frames = trajectories.frames;
    this.labels = trajectories.labels;
    this.positions = trajectories.positions.map((markers) => markers.map((p) => p && this.turn(p)));
    const index = new Map(this.labels.map((label, i) => [label, i]));
    this.links = this.linkLabels.map(([a, b]) => [index.get(a), index.get(b)]).filter((pair) => !pair.includes(undefined));
    this.filled = this.labels.map((label) => trajectories.filled[label] || []);
    if (this.scene) {
      for (const shape of [this.points, this.highlight, this.sticks]) shape.geometry.dispose(); // the old buffers
      const buffer = (geometry, name, values) => geometry.setAttribute(name, new THREE.Float32BufferAttribute(new Float32Array(values), 3));
      buffer(this.points.geometry, "position", 3 * this.labels.length);
      buffer(this.points.geometry, "color", 3 * this.labels.length);
      buffer(this.highlight.geometry, "position", 3);
      buffer(this.sticks.geometry, "position", 6 * this.links.length);
      if (!this.grid) this.addGrid();
    }
    this.seek(this.frame);
  }

  addGrid() {
    const all = this.positions.flat().filter(Boolean);
    this.grid = new THREE.GridHelper(8000, 16, 0x8899aa, 0xc8d0d8);
    this.grid.position.set(all.reduce((sum, p) => sum + p[0], 0) / all.length,
      all.reduce((low, p) => Math.min(low, p[1]), Infinity), all.reduce((sum, p) => sum + p[2], 0) / all.length);
    this.scene.add(this.grid);
  }

  /** Start or stop playing; returns whether it plays now. */
  toggle() {
    this.playing = !this.playing;
    if (this.playing) {
      let last = performance.now();
      const step = (now) => {
        if (!this.playing || !this.canvas.isConnected) return;
        this.time = (this.time + ((now - last) / 1000) * this.rate * this.speed) % this.frames;
        last = now;
        this.show(Math.floor(this.time));
        requestAnimationFrame(step);
      };
      requestAnimationFrame(step);
    }
    return this.playing;
  }

  seek(frame) {
    this.time = Math.max(0, Math.min(this.frames - 1, frame));
    this.show(Math.floor(this.time));
  }

  /** Draw `label`'s marker larger, with its label (null: none). */
  select(label) {
    this.selected = label === null ? -1 : this.labels.indexOf(label);
    this.show(this.frame);
  }

  /** The label of the point nearest the page position, within PICK_PIXELS, or null. */
  pick(clientX, clientY) {
    const box = this.canvas.getBoundingClientRect();
    let best = null;
    let nearest = PICK_PIXELS;
    this.positions[this.frame].forEach((p, m) => {
      if (!p) return;
      const [x, y] = this.onCanvas(p);
      const distance = Math.hypot(x - (clientX - box.left), y - (clientY - box.top));
      if (distance < nearest) [best, nearest] = [m, distance];
    });
    return best === null ? null : this.labels[best];
  }

  /** A scene point's pixel position on the canvas. */
  onCanvas(p) {
    const v = new THREE.Vector3(...p).project(this.camera);
    return [((v.x + 1) / 2) * this.canvas.clientWidth, ((1 - v.y) / 2) * this.canvas.clientHeight];
  }

  show(frame) {
    this.frame = frame;
    this.onFrame(frame);
    const now = this.positions[frame];
    const seen = now.filter(Boolean);
    if (seen.length) {
      const centre = [0, 1, 2].map((i) => seen.reduce((sum, p) => sum + p[i], 0) / seen.length);
      this.camera.position.set(centre[0] + 2000, centre[1] + 250, centre[2] + 2000);
      this.camera.lookAt(...centre);
      this.camera.updateMatrixWorld();
    }
    const chosen = now[this.selected];
    this.tag.hidden = !chosen;
    if (chosen) {
      const [x, y] = this.onCanvas(chosen);
      Object.assign(this.tag.style, { left: `${x}px`, top: `${y}px` });
      this.tag.textContent = this.labels[this.selected];
    }
    if (!this.scene) return;
    const points = this.points.geometry.attributes.position;
    const colours = this.points.geometry.attributes.color;
    let n = 0;
    now.forEach((p, m) => {
      if (!p) return;
      const filled = this.filled[m].some(([a, b]) => a <= frame && frame < b);
      points.setXYZ(n, ...p);
      colours.setXYZ(n, ...COLOURS[this.labels[m].startsWith("*") ? "unlabelled" : filled ? "filled" : "measured"]);
      n += 1;
    });
    this.points.geometry.setDrawRange(0, n);
    points.needsUpdate = colours.needsUpdate = true;
    if (chosen) this.highlight.geometry.attributes.position.setXYZ(0, ...chosen);
    this.highlight.geometry.setDrawRange(0, chosen ? 1 : 0);
    this.highlight.geometry.attributes.position.needsUpdate = true;
    const sticks = this.sticks.geometry.attributes.position;
    let k = 0;
    for (const [a, b] of this.links) {
      if (!now[a] || !now[b]) continue;
      sticks.setXYZ(k++, ...now[a]);
      sticks.setXYZ(k++, ...now[b]);
    }
    this.sticks.geometry.setDrawRange(0, k);
    sticks.needsUpdate = true;
    this.renderer.render(this.scene, this.camera);
  }
}
