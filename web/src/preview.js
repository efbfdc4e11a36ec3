// The PersonaGest motion preview: the SMPL-X skeleton in 3-D (three.js) with
// its audio in sync, from files (motion.js beside index.html) or live over a
// WebSocket (persona-client stream --preview_port). Bundled with three.js
// into one classic script at build time (esbuild), so the page also works
// opened straight from disk.
//
// Coordinates are SMPL-X's and glTF's: metres, +y up, the avatar facing +z,
// the camera in front of it.
import * as THREE from "three";

const errors = [];
function reportError(message) {
  errors.push(String(message));
  document.body.dataset.errors = String(errors.length);
  const box = document.getElementById("errors");
  if (box) {
    box.hidden = false;
    box.textContent = errors.join("\n");
  }
}
window.addEventListener("error", (event) => reportError(event.message));
window.addEventListener("unhandledrejection", (event) => reportError(event.reason));

// Joint positions of frames [first, first + count): one Float32Array of
// count * joints * 3 (a live viewer starts at the frame it joined on).
class FrameStore {
  constructor(joints) {
    this.joints = joints;
    this.first = 0;
    this.count = 0;
    this.data = new Float32Array(joints * 3 * 64);
  }
  append(positions) {
    const stride = this.joints * 3;
    if ((this.count + 1) * stride > this.data.length) {
      const grown = new Float32Array(this.data.length * 2);
      grown.set(this.data);
      this.data = grown;
    }
    this.data.set(positions, this.count * stride);
    this.count += 1;
  }
  static fromBase64(joints, base64) {
    const bytes = Uint8Array.from(atob(base64), (c) => c.charCodeAt(0));
    const store = new FrameStore(joints);
    store.data = new Float32Array(bytes.buffer);
    store.count = store.data.length / (joints * 3);
    return store;
  }
  // Positions at fractional frame `f`, linearly interpolated, into `out`.
  sample(f, out) {
    const stride = this.joints * 3;
    const clamped = Math.min(Math.max(f, 0), Math.max(this.count - 1, 0));
    const i = Math.floor(clamped);
    const j = Math.min(i + 1, this.count - 1);
    const w = clamped - i;
    for (let k = 0; k < stride; ++k) out[k] = this.data[i * stride + k] * (1 - w) + this.data[j * stride + k] * w;
  }
}

// The stick figure: a sphere per joint and a capsule per bone, instanced.
class Skeleton3D {
  constructor(scene, parents) {
    this.parents = parents;
    this.bones = parents.map((p, j) => [p, j]).filter(([p]) => p >= 0);
    const material = new THREE.MeshStandardMaterial({ color: 0xd9904a, roughness: 0.6 });
    const jointMaterial = new THREE.MeshStandardMaterial({ color: 0x3b6fb6, roughness: 0.5 });
    this.boneMesh = new THREE.InstancedMesh(new THREE.CylinderGeometry(1, 1, 1, 8), material, this.bones.length);
    this.jointMesh = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 12, 8), jointMaterial, parents.length);
    for (const mesh of [this.boneMesh, this.jointMesh]) {
      mesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
      mesh.frustumCulled = false;
      scene.add(mesh);
    }
    this.matrix = new THREE.Matrix4();
    this.a = new THREE.Vector3();
    this.b = new THREE.Vector3();
    this.up = new THREE.Vector3(0, 1, 0);
    this.q = new THREE.Quaternion();
    this.scale = new THREE.Vector3();
  }
  update(positions) {
    const head = 15;
    for (let j = 0; j < this.parents.length; ++j) {
      const radius = j === head ? 0.09 : j >= 25 ? 0.006 : j >= 22 ? 0.012 : 0.022;
      this.a.fromArray(positions, 3 * j);
      this.matrix.compose(this.a, this.q.identity(), this.scale.set(radius, radius, radius));
      this.jointMesh.setMatrixAt(j, this.matrix);
    }
    this.bones.forEach(([p, j], i) => {
      this.a.fromArray(positions, 3 * p);
      this.b.fromArray(positions, 3 * j);
      const length = this.a.distanceTo(this.b);
      const radius = j >= 25 ? 0.004 : j >= 22 ? 0.006 : 0.014;
      this.q.setFromUnitVectors(this.up, this.b.clone().sub(this.a).normalize());
      this.matrix.compose(this.a.add(this.b).multiplyScalar(0.5), this.q, this.scale.set(radius, length, radius));
      this.boneMesh.setMatrixAt(i, this.matrix);
    });
    this.boneMesh.instanceMatrix.needsUpdate = true;
    this.jointMesh.instanceMatrix.needsUpdate = true;
  }
}

function main() {
  const motion = window.PERSONA_MOTION;
  if (!motion) throw new Error("motion.js did not load: no PERSONA_MOTION");
  const params = new URLSearchParams(window.location.search);
  const canvas = document.getElementById("view");
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf2f0eb);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8070, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(1, 3, 4);
  scene.add(sun);
  const grid = new THREE.GridHelper(6, 24, 0xb0a898, 0xd6d0c4);
  scene.add(grid);
  const camera = new THREE.PerspectiveCamera(35, 1, 0.05, 50);
  const skeleton = new Skeleton3D(scene, motion.parents);

  const liveSetting = params.get("live") || motion.live;
  // "same-origin": the page came from persona-client's live preview server.
  const live = liveSetting === "same-origin" ? `ws://${window.location.host}/frames` : liveSetting;
  const store = live ? new FrameStore(motion.joints) : FrameStore.fromBase64(motion.joints, motion.positions);
  const positions = new Float32Array(motion.joints * 3);
  const audio = document.getElementById("audio");
  const button = document.getElementById("play");
  const slider = document.getElementById("time");
  const clock = document.getElementById("clock");
  const status = document.getElementById("status");
  const duration = () => store.count / motion.fps;
  let pausedAt = Number(params.get("t") || 0);
  let startedAt = null;  // performance.now() of time 0 while playing without audio.

  if (motion.audio && !live) {
    audio.src = motion.audio;
  } else {
    audio.hidden = true;
  }
  const hasAudio = () => !audio.hidden && audio.src;
  const now = () => {
    if (live) return Math.max(0, (store.count - 1) / motion.fps - 0.1);  // 100 ms of jitter buffer.
    if (hasAudio()) return audio.paused ? pausedAt : audio.currentTime;
    return startedAt === null ? pausedAt : (performance.now() - startedAt) / 1000;
  };
  const playing = () => (hasAudio() ? !audio.paused : startedAt !== null);
  function play() {
    if (hasAudio()) {
      audio.currentTime = pausedAt;
      return audio.play();
    }
    startedAt = performance.now() - pausedAt * 1000;
    return Promise.resolve();
  }
  function pause() {
    pausedAt = now();
    if (hasAudio()) audio.pause();
    startedAt = null;
  }
  function seek(seconds) {
    pausedAt = Math.min(Math.max(seconds, 0), duration());
    if (hasAudio()) audio.currentTime = pausedAt;
    if (startedAt !== null) startedAt = performance.now() - pausedAt * 1000;
  }
  button.addEventListener("click", () => (playing() ? pause() : play()));
  slider.addEventListener("input", () => seek((Number(slider.value) / 1000) * duration()));
  audio.addEventListener("seeked", () => { if (audio.paused) pausedAt = audio.currentTime; });

  if (live) {
    const socket = new WebSocket(live);
    socket.binaryType = "arraybuffer";
    socket.addEventListener("open", () => { status.textContent = "live: connected"; });
    socket.addEventListener("close", () => { status.textContent = `live: closed after ${store.count} frames`; });
    socket.addEventListener("message", (event) => {
      // One frame per message: its index (uint32) then joints * 3 float32.
      const view = new DataView(event.data);
      const index = view.getUint32(0, true);
      if (store.count === 0) store.first = index;
      if (index !== store.first + store.count) {
        reportError(`live frame ${index} arrived, expected ${store.first + store.count}`);
      }
      store.append(new Float32Array(event.data.slice(4)));
    });
    button.hidden = slider.hidden = true;
  }

  const target = new THREE.Vector3();
  function resize() {
    const width = canvas.clientWidth, height = canvas.clientHeight;
    if (canvas.width !== width || canvas.height !== height) {
      renderer.setSize(width, height, false);
      camera.aspect = width / Math.max(height, 1);
      camera.updateProjectionMatrix();
    }
  }
  function render() {
    resize();
    const t = Math.min(now(), duration());
    if (store.count > 0) {
      store.sample(t * motion.fps, positions);
      skeleton.update(positions);
      // Follow the pelvis (joint 0) over the ground, from the front.
      target.set(positions[0], 0.95, positions[2]);
      camera.position.set(target.x, 1.15, target.z + 3.3);
      camera.lookAt(target);
      grid.position.set(Math.round(positions[0] * 4) / 4, 0, Math.round(positions[2] * 4) / 4);
    }
    renderer.render(scene, camera);
    clock.textContent = `${t.toFixed(2)} / ${duration().toFixed(2)} s`;
    if (!live && document.activeElement !== slider) slider.value = String(duration() > 0 ? (t / duration()) * 1000 : 0);
    button.textContent = playing() ? "Pause" : "Play";
    if (!live && playing() && t >= duration()) pause();
    requestAnimationFrame(render);
  }
  render();
  window.personaPreview = { ready: true, play, pause, seek, now, playing, frames: () => store.count, duration, errors };
  document.body.dataset.ready = "1";
}

try {
  main();
} catch (error) {
  reportError(error && error.stack ? error.stack : error);
}
