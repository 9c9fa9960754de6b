// 3-D playback of the labelled markers as a stick figure (three.js), following the subject.
import * as THREE from "three";

const TO_SCENE = { // lab axes to three.js's (y up), keeping the frame right-handed
  x: ([a, b, c]) => [b, a, -c],
  y: ([a, b, c]) => [a, b, c],
  z: ([a, b, c]) => [a, c, -b],
};

export class Playback {
  /** `onFrame(f)` is called whenever the shown frame changes. */
  constructor(canvas, trajectories, links, report, onFrame) {
    this.onFrame = onFrame;
    this.rate = trajectories.rate;
    this.frames = trajectories.frames;
    this.speed = 1;
    this.time = 0;
    this.playing = false;
    this.canvas = canvas;
    const turn = TO_SCENE[report.vertical_axis];
    this.positions = trajectories.positions.map((markers) => markers.map((p) => p && turn(p)));
    const index = Object.fromEntries(trajectories.labels.map((label, i) => [label, i]));
    this.links = links.map(([a, b]) => [index[a], index[b]]);
    this.filled = trajectories.labels.map((label) => report.markers[label].gaps_filled);
    try {
      this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
    } catch {
      this.canvas = Object.assign(document.createElement("p"), {
        className: "error", textContent: "The 3-D view needs WebGL, which this browser does not offer." });
      canvas.replaceWith(this.canvas);
      return;
    }
    this.build(canvas);
  }

  build(canvas) {
    const ratio = window.devicePixelRatio || 1;
    this.renderer.setPixelRatio(ratio);
    this.renderer.setSize(canvas.clientWidth, canvas.clientHeight, false);
    this.renderer.setClearColor(0xf4f6f8);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(40, canvas.clientWidth / canvas.clientHeight, 10, 50000);
    const markers = this.positions[0].length;
    this.points = new THREE.BufferGeometry();
    this.points.setAttribute("position", new THREE.Float32BufferAttribute(new Float32Array(3 * markers), 3));
    this.points.setAttribute("color", new THREE.Float32BufferAttribute(new Float32Array(3 * markers), 3));
    this.scene.add(new THREE.Points(this.points, new THREE.PointsMaterial({ size: 7, sizeAttenuation: false, vertexColors: true })));
    this.sticks = new THREE.BufferGeometry();
    this.sticks.setAttribute("position", new THREE.Float32BufferAttribute(new Float32Array(6 * this.links.length), 3));
    this.scene.add(new THREE.LineSegments(this.sticks, new THREE.LineBasicMaterial({ color: 0x102a43, linewidth: 2 })));
    const all = this.positions.flat().filter(Boolean);
    const grid = new THREE.GridHelper(8000, 16, 0x8899aa, 0xc8d0d8);
    grid.position.set(all.reduce((sum, p) => sum + p[0], 0) / all.length,
      all.reduce((low, p) => Math.min(low, p[1]), Infinity),
      all.reduce((sum, p) => sum + p[2], 0) / all.length);
    this.scene.add(grid);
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

  show(frame) {
    this.onFrame(frame);
    if (!this.scene) return;
    const now = this.positions[frame];
    const points = this.points.attributes.position;
    const colors = this.points.attributes.color;
    let n = 0;
    now.forEach((p, m) => {
      if (!p) return;
      const filled = this.filled[m].some(([a, b]) => a <= frame && frame < b);
      points.setXYZ(n, ...p);
      colors.setXYZ(n, ...(filled ? [0.89, 0.45, 0] : [0.04, 0.34, 0.82]));
      n += 1;
    });
    this.points.setDrawRange(0, n);
    points.needsUpdate = colors.needsUpdate = true;
    const sticks = this.sticks.attributes.position;
    let k = 0;
    for (const [a, b] of this.links) {
      if (!now[a] || !now[b]) continue;
      sticks.setXYZ(k++, ...now[a]);
      sticks.setXYZ(k++, ...now[b]);
    }
    this.sticks.setDrawRange(0, k);
    sticks.needsUpdate = true;
    const seen = now.filter(Boolean);
    if (seen.length) {
      const centre = [0, 1, 2].map((i) => seen.reduce((sum, p) => sum + p[i], 0) / seen.length);
      this.camera.position.set(centre[0] + 2000, centre[1] + 250, centre[2] + 2000);
      this.camera.lookAt(...centre);
    }
    this.renderer.render(this.scene, this.camera);
  }
}
