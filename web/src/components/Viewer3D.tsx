// Interactive 3D view (three.js) of a run's reconstructed motion at the time cursor: the SMPL
// skeleton, floor grid, per-foot simulated GRF arrows, contact highlights, fall-recovery tint.
import { useEffect, useRef, useSyncExternalStore } from "react";
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { BONES, FOOT_JOINTS, NUM_JOINTS, jointAt, sideOf, type Motion, type Side } from "../lib/skeleton";
import type { Timeline } from "../lib/timeline";

const COLORS: Record<Side, number> = { left: 0x1f6fd1, right: 0xe0731b, center: 0x6b7280 };
const CONTACT_COLOR = 0x16a34a;
const BACKGROUND = 0xf3f5f8;
const RECOVERY_BACKGROUND = 0xfbe4e4;
const GRF_METRES_PER_BODY_WEIGHT = 0.8;
const FLOOR_M = 40;
const CAMERA_OFFSET = new THREE.Vector3(1.9, 0.45, 2.6);

interface Props {
  motion: Motion;
  timeline: Timeline;
  /** body weight (N) scaling the GRF arrows */
  bodyWeight: number | null;
}

interface Rig {
  renderer: THREE.WebGLRenderer;
  scene: THREE.Scene;
  camera: THREE.PerspectiveCamera;
  controls: OrbitControls;
  bones: THREE.Mesh[];
  joints: THREE.Mesh[];
  arrows: THREE.ArrowHelper[];
  jointMaterials: Record<Side, THREE.MeshStandardMaterial>;
  contactMaterial: THREE.MeshStandardMaterial;
  lastPelvis: THREE.Vector3 | null;
}

const UP = new THREE.Vector3(0, 1, 0);

/** A floor texture of 1 m cells with 0.5 m minor lines (a textured plane rather than grid
 * lines, which some renderers drop where they pass behind the camera). */
function gridTexture(renderer: THREE.WebGLRenderer): THREE.CanvasTexture {
  const c = document.createElement("canvas");
  c.width = c.height = 128;
  const g = c.getContext("2d")!;
  g.fillStyle = "#e4e9ef";
  g.fillRect(0, 0, 128, 128);
  g.strokeStyle = "#b9c3ce";
  g.lineWidth = 2;
  g.beginPath();
  g.moveTo(64, 0);
  g.lineTo(64, 128);
  g.moveTo(0, 64);
  g.lineTo(128, 64);
  g.stroke();
  g.strokeStyle = "#7f8c9b";
  g.lineWidth = 4;
  g.strokeRect(0, 0, 128, 128);
  const t = new THREE.CanvasTexture(c);
  t.wrapS = t.wrapT = THREE.RepeatWrapping;
  t.repeat.set(FLOOR_M, FLOOR_M);
  t.anisotropy = renderer.capabilities.getMaxAnisotropy();
  t.colorSpace = THREE.SRGBColorSpace;
  return t;
}

function buildRig(canvas: HTMLCanvasElement): Rig {
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
  renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(BACKGROUND);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(3, 6, 4);
  scene.add(sun);
  const floor = new THREE.Mesh(
    new THREE.PlaneGeometry(FLOOR_M, FLOOR_M),
    new THREE.MeshStandardMaterial({ map: gridTexture(renderer), roughness: 1 }),
  );
  floor.rotation.x = -Math.PI / 2;
  scene.add(floor);
  const camera = new THREE.PerspectiveCamera(40, 16 / 9, 0.05, 200);
  camera.position.set(0, 0.9, 0).add(CAMERA_OFFSET);
  const controls = new OrbitControls(camera, canvas);
  controls.target.set(0, 0.9, 0);
  controls.enableDamping = false;
  controls.update();

  const jointMaterials = {
    left: new THREE.MeshStandardMaterial({ color: COLORS.left, roughness: 0.6 }),
    right: new THREE.MeshStandardMaterial({ color: COLORS.right, roughness: 0.6 }),
    center: new THREE.MeshStandardMaterial({ color: COLORS.center, roughness: 0.6 }),
  };
  const contactMaterial = new THREE.MeshStandardMaterial({ color: CONTACT_COLOR, emissive: 0x0a4d22 });
  const boneGeometry = new THREE.CylinderGeometry(1, 1, 1, 10);
  const bones = BONES.map(([child]) => {
    const m = new THREE.Mesh(boneGeometry, jointMaterials[sideOf(child)]);
    scene.add(m);
    return m;
  });
  const sphere = new THREE.SphereGeometry(1, 16, 12);
  const joints = Array.from({ length: NUM_JOINTS }, (_, j) => {
    const m = new THREE.Mesh(sphere, jointMaterials[sideOf(j)]);
    const r = j === 15 ? 0.09 : 0.035; // the head
    m.scale.setScalar(r);
    scene.add(m);
    return m;
  });
  const arrows = [COLORS.left, COLORS.right].map((c) => {
    const a = new THREE.ArrowHelper(UP, new THREE.Vector3(), 1, c, 0.08, 0.05);
    a.visible = false;
    scene.add(a);
    return a;
  });
  return { renderer, scene, camera, controls, bones, joints, arrows, jointMaterials, contactMaterial, lastPelvis: null };
}

const a = new THREE.Vector3();
const b = new THREE.Vector3();
const dir = new THREE.Vector3();

function pose(rig: Rig, motion: Motion, frame: number, bodyWeight: number | null): void {
  for (let j = 0; j < NUM_JOINTS; j++) rig.joints[j].position.set(...jointAt(motion, frame, j));
  BONES.forEach(([c, p], i) => {
    a.set(...jointAt(motion, frame, c));
    b.set(...jointAt(motion, frame, p));
    dir.subVectors(a, b);
    const len = dir.length();
    const bone = rig.bones[i];
    bone.position.addVectors(a, b).multiplyScalar(0.5);
    bone.scale.set(0.022, Math.max(len, 1e-4), 0.022);
    if (len > 1e-6) bone.quaternion.setFromUnitVectors(UP, dir.divideScalar(len));
  });
  FOOT_JOINTS.forEach((j, s) => {
    const inContact = motion.contact ? motion.contact[frame * 2 + s] > 0.5 : false;
    rig.joints[j].material = inContact ? rig.contactMaterial : rig.jointMaterials[s === 0 ? "left" : "right"];
    rig.joints[j].scale.setScalar(inContact ? 0.05 : 0.035);
    const arrow = rig.arrows[s];
    if (!motion.grf || !bodyWeight) {
      arrow.visible = false;
      return;
    }
    const i = (frame * 2 + s) * 3;
    dir.set(motion.grf[i], motion.grf[i + 1], motion.grf[i + 2]);
    const force = dir.length();
    arrow.visible = force > 0.02 * bodyWeight;
    if (!arrow.visible) return;
    const ankle = jointAt(motion, frame, j);
    arrow.position.set(ankle[0], 0.005, ankle[2]);
    arrow.setDirection(dir.divideScalar(force));
    arrow.setLength(Math.max(0.1, (force / bodyWeight) * GRF_METRES_PER_BODY_WEIGHT), 0.08, 0.05);
  });
  const recovered = motion.recovered ? motion.recovered[frame] > 0.5 : false;
  (rig.scene.background as THREE.Color).setHex(recovered ? RECOVERY_BACKGROUND : BACKGROUND);
  // the camera follows the pelvis over the floor, keeping the viewer's angle and distance
  const pelvis = new THREE.Vector3(...jointAt(motion, frame, 0));
  pelvis.y = 0.9;
  if (rig.lastPelvis) {
    const delta = pelvis.clone().sub(rig.lastPelvis);
    rig.camera.position.add(delta);
    rig.controls.target.add(delta);
  } else {
    rig.controls.target.copy(pelvis);
    rig.camera.position.copy(pelvis).add(CAMERA_OFFSET);
  }
  rig.lastPelvis = pelvis;
  rig.controls.update();
}

export function Viewer3D({ motion, timeline, bodyWeight }: Props) {
  const wrap = useRef<HTMLDivElement>(null);
  const canvas = useRef<HTMLCanvasElement>(null);
  const rig = useRef<Rig | null>(null);
  const state = useSyncExternalStore(timeline.subscribe, timeline.getState);
  const frame = timeline.frame(state.time);
  const recovered = motion.recovered ? motion.recovered[frame] > 0.5 : false;

  useEffect(() => {
    const r = buildRig(canvas.current!);
    const box = wrap.current!;
    rig.current = r;
    const draw = () => r.renderer.render(r.scene, r.camera);
    r.controls.addEventListener("change", draw);
    const resize = () => {
      const w = box.clientWidth;
      const h = Math.round(w * 9 / 16);
      r.renderer.setSize(w, h, false);
      r.camera.aspect = w / h;
      r.camera.updateProjectionMatrix();
      draw();
    };
    const ro = new ResizeObserver(resize);
    ro.observe(box);
    resize();
    return () => {
      ro.disconnect();
      r.controls.dispose();
      r.renderer.dispose();
      rig.current = null;
    };
  }, []);

  useEffect(() => {
    const r = rig.current;
    if (!r) return;
    pose(r, motion, frame, bodyWeight);
    r.renderer.render(r.scene, r.camera);
  }, [motion, frame, bodyWeight]);

  return (
    <div className="viewer" ref={wrap}>
      <canvas
        ref={canvas}
        className="viewer-canvas"
        data-testid="viewer-canvas"
        role="img"
        aria-label={`3D view of the reconstructed motion at frame ${frame + 1} of ${motion.frames}; drag to orbit, scroll to zoom`}
      />
      <div className="viewer-legend" aria-hidden="true">
        <span className="swatch swatch-left" /> left <span className="swatch swatch-right" /> right{" "}
        <span className="swatch swatch-contact" /> foot contact · arrows: simulated GRF
      </div>
      {recovered && (
        <div className="viewer-flag" role="status">
          fall recovery: kinematic estimate shown
        </div>
      )}
    </div>
  );
}
