// Plays a treesway VAT set (SideFX Labs VAT 3.0, Rigid-Body Dynamics layout)
// with three.js: the static mesh NAME_mesh.glb, the half-float textures
// NAME_pos.exr, NAME_pos2.exr, NAME_rot.exr and NAME_data.json.
//
// Per vertex (as the Labs rigid shader): the piece's texel address in uv1, its
// rest pivot in (uv2.x, uv3.x, 1 - v3) (glTF stores 1 - v: here uv3.y is the
// pivot's z), frame f of the piece in row (row0 + f * rows_per_frame) from the
// top; position = rotate(q, rest - pivot) + P. Rotations are the three
// smallest quaternion components with the left-out one's index in the
// position's alpha (x 4); rotation alpha is the signed angle to the next
// frame (half turns), used to interpolate between frames.
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { EXRLoader } from "three/addons/loaders/EXRLoader.js";

const VERTEX_HEAD = /* glsl */ `
uniform sampler2D vatPos;
uniform sampler2D vatPos2;
uniform sampler2D vatRot;
uniform float vatFrame;       // 0 .. frames - 1, fractional between frames
uniform float vatFrames;
uniform float vatRowsPerFrame;
attribute vec2 vatAddress;    // glTF TEXCOORD_1
attribute vec2 vatPivotX;     // glTF TEXCOORD_2
attribute vec2 vatPivotYZ;    // glTF TEXCOORD_3

vec4 vatQuat(vec3 r, float index) {
  float w = sqrt(max(0.0, 1.0 - dot(r, r)));
  if (index > 2.5) return vec4(r.x, r.y, -w, -r.z);
  if (index > 1.5) return vec4(r.x, -w, r.z, -r.y);
  if (index > 0.5) return vec4(w, r.y, r.z, r.x);
  return vec4(r, w);
}
vec3 vatRotate(vec4 q, vec3 v) { return v + 2.0 * cross(q.xyz, cross(q.xyz, v) + q.w * v); }
ivec2 vatTexel(float frame) {
  ivec2 size = textureSize(vatPos, 0);
  int col = int(floor(vatAddress.x * float(size.x)));
  int row = int(floor(vatAddress.y * float(size.y))) + int(frame) * int(vatRowsPerFrame);
  return ivec2(col, size.y - 1 - row);  // EXRLoader puts the image's top row last
}
void vatPose(out vec4 q, out vec3 p) {
  float f0 = floor(vatFrame);
  float t = vatFrame - f0;
  float f1 = min(f0 + 1.0, vatFrames - 1.0);
  ivec2 a = vatTexel(f0);
  ivec2 b = vatTexel(f1);
  vec4 pa = texelFetch(vatPos, a, 0);
  vec4 pb = texelFetch(vatPos, b, 0);
  vec4 ra = texelFetch(vatRot, a, 0);
  vec4 rb = texelFetch(vatRot, b, 0);
  vec4 qa = vatQuat(ra.xyz, floor(pa.w * 4.0));
  vec4 qb = vatQuat(rb.xyz, floor(pb.w * 4.0));
  if (ra.w < 0.0) qb = -qb;
  q = normalize(mix(qa, qb, t));
  vec3 p0 = pa.xyz + texelFetch(vatPos2, a, 0).xyz * 0.01;
  vec3 p1 = pb.xyz + texelFetch(vatPos2, b, 0).xyz * 0.01;
  p = mix(p0, p1, t);
}
`;

export function vatMaterial(material, uniforms) {
  material.onBeforeCompile = (shader) => {
    Object.assign(shader.uniforms, uniforms);
    shader.vertexShader = VERTEX_HEAD + shader.vertexShader
      .replace("#include <beginnormal_vertex>", `#include <beginnormal_vertex>
        vec4 vatQ; vec3 vatP; vatPose(vatQ, vatP);
        objectNormal = vatRotate(vatQ, objectNormal);
        #ifdef USE_TANGENT
        objectTangent = vatRotate(vatQ, objectTangent);
        #endif`)
      .replace("#include <begin_vertex>", `#include <begin_vertex>
        vec3 vatPivot = vec3(vatPivotX.x, vatPivotYZ.x, vatPivotYZ.y);
        transformed = vatRotate(vatQ, transformed - vatPivot) + vatP;`);
  };
  material.needsUpdate = true;
  return material;
}

function loadEXR(url) {
  return new Promise((resolve, reject) => new EXRLoader().load(url, (tex) => {
    tex.minFilter = THREE.NearestFilter;
    tex.magFilter = THREE.NearestFilter;
    tex.generateMipmaps = false;
    resolve(tex);
  }, undefined, reject));
}

// Load a VAT set from `base` (a folder URL ending in "/") named `name`;
// resolves to { object, data, uniforms, setTime(seconds) }.
export async function loadVat(base, name) {
  const data = await (await fetch(`${base}${name}_data.json`)).json();
  const [pos, pos2, rot, gltf] = await Promise.all([
    loadEXR(`${base}${name}_pos.exr`), loadEXR(`${base}${name}_pos2.exr`), loadEXR(`${base}${name}_rot.exr`),
    new GLTFLoader().loadAsync(`${base}${name}_mesh.glb`),
  ]);
  const uniforms = {
    vatPos: { value: pos }, vatPos2: { value: pos2 }, vatRot: { value: rot },
    vatFrame: { value: 0 }, vatFrames: { value: data["Frame Count"] }, vatRowsPerFrame: { value: data.rows_per_frame },
  };
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    const g = o.geometry;
    g.setAttribute("vatAddress", g.getAttribute("uv1"));
    g.setAttribute("vatPivotX", g.getAttribute("uv2"));
    g.setAttribute("vatPivotYZ", g.getAttribute("uv3"));
    o.frustumCulled = false;  // the shader moves the vertices
    vatMaterial(o.material, uniforms);
  });
  const fps = data["Houdini FPS"];
  const frames = data["Frame Count"];
  return {
    object: gltf.scene, data, uniforms,
    setTime(seconds) {
      const span = (frames - 1) / fps;
      const t = data.loop ? ((seconds % span) + span) % span : Math.min(Math.max(seconds, 0), span);
      uniforms.vatFrame.value = Math.min(t * fps, frames - 1);
    },
  };
}
