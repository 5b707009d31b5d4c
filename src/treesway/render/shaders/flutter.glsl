// Leaf flutter on the GPU (paper §2.2, Eqs. 7-10): the same math as the CPU
// kernel treesway.leaves.leaf_frame, per leaf:
//   gain    = min(|wind at the leaf's branch| / reference speed, max gain)  (CPU, per branch)
//   angle_c = gain * amplitude_c * lerp(table[index_c], phase + offset_c)   (wrap-around)
//   angle_R += spiral * angle_X
//   angle_Y += -tilt s |s| / (1 + s^2),  s = (branch's wind in its frame / tilt speed) . rest normal
//   M = [rot_b | pos_b] * [leaf_rot | leaf_offset] * R_Y(angle_X) R_X(angle_Y) R_Z(angle_R)
// Included by leaf_capture.glsl: a transform feedback pass, once per leaf and
// frame, whose output buffer the leaf draw (leaf.glsl) reads as its instance
// rows and which the tests read back against the CPU reference, so the tested
// code is the drawn code. (Once per leaf, not once per quad corner: on Mesa's
// llvmpipe vertex shaders run on one thread.)
//
// Precision: the table position phase + offset is kept as an exact integer
// sample plus a fraction. The CPU gives the phase (t * rate, float64) reduced
// modulo the table length as (u_phase_i, u_phase_f); every leaf's offset comes
// as (integer, fraction) too, so float32 only ever holds fractions in [0, 2).
uniform sampler2D u_bones;     // BranchTexture: 3 RGBA32F texels per branch, rows of world-from-branch
uniform sampler2D u_noise;     // (length, n_tables) R32F noise tables, read with texelFetch only
uniform sampler2D u_gain;      // BranchTexture: 1 RGBA32F texel per branch: the wind gain, then the
                               // branch's wind in its frame over the tilt speed
uniform int u_phase_i;         // floor(t * rate) mod length
uniform float u_phase_f;       // fract(t * rate)
uniform vec3 u_amplitude;      // (W_X, W_Y, W_R), radians
uniform float u_spiral;        // a in Eq. 9
uniform float u_tilt;          // the blades' largest turn from the wind, radians (0: none)
in int in_leaf_branch;         // terminal branch of the leaf
in vec3 in_leaf_rot0;          // rows of the leaf's rest rotation in its branch frame
in vec3 in_leaf_rot1;
in vec3 in_leaf_rot2;
in vec3 in_leaf_offset;        // petiole base in the branch frame, m
in ivec3 in_noise_index;       // table of each channel (X, Y, R)
in ivec3 in_noise_offset_i;    // integer part of each channel's start offset, samples
in vec3 in_noise_offset_f;     // fractional part

float flutter_noise(int table, int offset_i, float offset_f) {
    int n_len = textureSize(u_noise, 0).x;
    float s = u_phase_f + offset_f;        // in [0, 2)
    float carry = floor(s);
    float w = s - carry;
    int j0 = (u_phase_i + offset_i + int(carry)) % n_len;
    int j1 = (j0 + 1) % n_len;
    float a = texelFetch(u_noise, ivec2(j0, table), 0).r;
    float b = texelFetch(u_noise, ivec2(j1, table), 0).r;
    return a * (1.0 - w) + b * w;
}

vec3 flutter_angles() {
    vec4 g = branch_texel(u_gain, in_leaf_branch, 0, 1);
    float gain = g.r;
    vec3 ang;
    ang.x = flutter_noise(in_noise_index.x, in_noise_offset_i.x, in_noise_offset_f.x);
    ang.y = flutter_noise(in_noise_index.y, in_noise_offset_i.y, in_noise_offset_f.y);
    ang.z = flutter_noise(in_noise_index.z, in_noise_offset_i.z, in_noise_offset_f.z);
    ang *= gain * u_amplitude;
    ang.z += u_spiral * ang.x;             // Eqs. 9-10: spiral angle
    // the blade's turn from the wind across it (its rest normal: the rest rotation's column Y)
    float s = dot(g.gba, vec3(in_leaf_rot0.y, in_leaf_rot1.y, in_leaf_rot2.y));
    ang.y -= u_tilt * (s * abs(s)) / (1.0 + s * s);
    return ang;
}

// Rows of the leaf's world-from-leaf matrix (3 x 4; the last row is 0 0 0 1).
void leaf_matrix_rows(out vec4 row0, out vec4 row1, out vec4 row2) {
    int b = in_leaf_branch;
    vec4 b0, b1, b2;
    bone_rows(u_bones, b, b0, b1, b2);
    vec3 ang = flutter_angles();
    float cx = cos(ang.x), sx = sin(ang.x);
    float cy = cos(ang.y), sy = sin(ang.y);
    float cr = cos(ang.z), sr = sin(ang.z);
    // GLSL matrices are built column by column: transpose(mat3(rows)) takes rows
    mat3 R_Y = transpose(mat3(cx, 0.0, sx,   0.0, 1.0, 0.0,   -sx, 0.0, cx));
    mat3 R_X = transpose(mat3(1.0, 0.0, 0.0,   0.0, cy, -sy,   0.0, sy, cy));
    mat3 R_Z = transpose(mat3(cr, -sr, 0.0,   sr, cr, 0.0,   0.0, 0.0, 1.0));
    mat3 branch = transpose(mat3(b0.xyz, b1.xyz, b2.xyz));
    mat3 rest = transpose(mat3(in_leaf_rot0, in_leaf_rot1, in_leaf_rot2));
    mat3 m = transpose(branch * rest * (R_Y * R_X * R_Z));   // columns of m are now rows
    vec3 t = vec3(b0.w, b1.w, b2.w) + branch * in_leaf_offset;
    row0 = vec4(m[0], t.x);
    row1 = vec4(m[1], t.y);
    row2 = vec4(m[2], t.z);
}
