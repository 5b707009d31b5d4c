// A small three.js stage shared by the example pages: renderer, sky-blue
// background, sun and hemisphere light, ground, a camera framing an object.
import * as THREE from "three";

export function stage(query) {
  const w = parseInt(query.get("w") || innerWidth, 10);
  const h = parseInt(query.get("h") || innerHeight, 10);
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setSize(w, h);
  renderer.setPixelRatio(1);
  document.body.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xb8cfe0);
  scene.add(new THREE.HemisphereLight(0xdde8f5, 0x5a6b3a, 1.2));
  const sun = new THREE.DirectionalLight(0xfff2dd, 2.4);
  sun.position.set(4, 10, 6);
  scene.add(sun);
  const ground = new THREE.Mesh(new THREE.CircleGeometry(40, 48), new THREE.MeshStandardMaterial({ color: 0x6b8a45 }));
  ground.rotation.x = -Math.PI / 2;
  scene.add(ground);
  const camera = new THREE.PerspectiveCamera(40, w / h, 0.05, 500);
  function frame(object) {
    const box = new THREE.Box3().setFromObject(object);
    const size = box.getSize(new THREE.Vector3());
    const centre = box.getCenter(new THREE.Vector3());
    const dist = parseFloat(query.get("camera") || 0) || 0.62 * Math.max(size.y, size.x) / Math.tan((40 * Math.PI) / 360);
    const zoom = parseFloat(query.get("zoom") || 1);
    centre.y = box.min.y + size.y * parseFloat(query.get("look") || 0.5);
    if (query.has("target")) centre.fromArray(query.get("target").split(",").map(parseFloat));  // x,y,z, m
    camera.position.set(centre.x + 0.35 * dist / zoom, centre.y + 0.1 * dist / zoom, centre.z + dist / zoom);
    camera.lookAt(centre);
  }
  return { renderer, scene, camera, frame };
}
