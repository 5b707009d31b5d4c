// Leaves: one instanced quad per leaf, cut to a leaf outline in the fragment
// shader, lit from both sides with translucency. The per-leaf world matrix
// (the simulation's leaf transform) arrives as three instance rows. Outlines
// (in_size.z): 0 broad (lobed, serrate), 1 ovate (small, pointed, toothed),
// 2 needle (a flat conifer shoot: a twig with rows of needles). With
// WIND_SHEEN defined, the blade pales toward its underside by its branch's
// wind sheen (treesway.render.sheen); without, the code is not there.
#ifdef VERTEX_SHADER
uniform mat4 u_view_proj;
in vec2 in_corner;          // (across -1..1, along 0..1)
in vec4 in_row0;            // rows of the leaf's world-from-local matrix
in vec4 in_row1;
in vec4 in_row2;
in vec3 in_size;            // (length, width) m, outline code
in vec4 in_tint;            // rgb albedo, a = ambient occlusion 0..1
#ifdef WIND_SHEEN
in int in_branch;           // the leaf's terminal branch
uniform sampler2D u_sheen;  // BranchTexture: 1 R32F texel per branch, the wind sheen 0..1
flat out float v_sheen;
#endif
out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;
out vec4 v_tint;
out vec3 v_shadow;
flat out int v_shape;
#ifndef LEAF_PETIOLE
#define LEAF_PETIOLE 0.14
#endif
const float PETIOLE = LEAF_PETIOLE; // share of the quad's length taken by the stalk (treesway.geometry)
void main() {
    float len = in_size.x / (1.0 - PETIOLE);
    vec4 p = vec4(in_corner.x * 0.5 * in_size.y, 0.0, in_corner.y * len, 1.0);
    v_world = vec3(dot(in_row0, p), dot(in_row1, p), dot(in_row2, p));
    v_normal = vec3(in_row0.y, in_row1.y, in_row2.y);   // leaf Y: the blade normal
    v_uv = vec2(in_corner.x, (in_corner.y - PETIOLE) / (1.0 - PETIOLE));
    v_tint = in_tint;
    v_shape = int(in_size.z + 0.5);
#ifdef WIND_SHEEN
    v_sheen = branch_texel(u_sheen, in_branch, 0, 1).r;
#endif
    vec3 n = normalize(v_normal);
    v_shadow = shadow_coord(v_world, dot(n, u_light_dir) < 0.0 ? -n : n, 0.0);
    gl_Position = u_view_proj * vec4(v_world, 1.0);
}
#endif

#ifdef FRAGMENT_SHADER
in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
in vec4 v_tint;
in vec3 v_shadow;
flat in int v_shape;
#ifdef WIND_SHEEN
flat in float v_sheen;
#endif
out vec4 f_color;
void main() {
    if (lod_hidden()) discard;
    float t = v_uv.y;               // 0 at blade base, 1 at tip
    float a = abs(v_uv.x);          // 0 on the midrib, 1 at the quad edge
    float needle = 0.0;             // 1 on a needle, 0 on the shoot's twig
    if (t < 0.0) {                  // petiole
        if (a > 0.07) discard;
    } else if (v_shape == 2) {      // conifer shoot: needles slanting forward from a twig, shorter to the tip
        float reach = 1.0 - 0.55 * t;
        float row = fract(t * 16.0 - a * 2.2);
        if (a > reach || (a > 0.06 && row > 0.42)) discard;
        needle = step(0.06, a);
    } else if (v_shape == 1) {      // ovate: widest low, drawn to a point, toothed
        float w = pow(sin(3.14159 * pow(clamp(t, 0.0, 1.0), 0.62)), 0.9);
        w *= 1.0 - 0.07 * (1.0 - abs(sin(t * 30.0)));
        if (a > w) discard;
    } else {
        float w = pow(sin(3.14159 * pow(clamp(t, 0.0, 1.0), 0.72)), 0.85);
        w *= 1.0 - 0.025 * (1.0 - abs(sin(t * 46.0)));  // fine serration
        if (a > w) discard;
    }
    if (u_shadow_pass == 1) { f_color = vec4(1.0); return; }
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    vec3 albedo = v_tint.rgb;
    if (!gl_FrontFacing) albedo *= UNDERSIDE_TINT;                // paler underside
#ifdef WIND_SHEEN
    if (v_sheen > 0.0) albedo = mix(albedo, sheen_albedo(v_tint.rgb), v_sheen);  // a gust turns it up
#endif
    float vein = max(1.0 - a / 0.06, 0.0) * step(0.0, t)
               + 0.5 * smoothstep(0.9, 1.0, 1.0 - abs(fract(t * 5.0 - a * 1.4) - 0.5) * 2.0) * (1.0 - a);
    if (v_shape == 2) vein = 0.0;
    albedo = mix(albedo, albedo * vec3(1.25, 1.3, 0.9), clamp(vein, 0.0, 1.0) * 0.45);
    if (v_shape == 2 && needle < 0.5) albedo = vec3(0.16, 0.11, 0.06);  // the shoot's twig
    if (t < 0.0) albedo = vec3(0.35, 0.38, 0.16);
    float ao = v_tint.a;
    float ndl = dot(n, u_light_dir);
    float diff = max(ndl, 0.0);
    float trans = max(-ndl, 0.0) * 0.55;                       // light through the blade
    vec3 view = normalize(u_eye - v_world);
    vec3 h = normalize(view + u_light_dir);
    float spec = pow(max(dot(n, h), 0.0), 24.0) * 0.12 * step(0.0, ndl);
    float vis = sun_visibility(v_shadow);
    vec3 sun = u_sun_color * (diff + trans * vec3(0.9, 1.0, 0.45)) * (0.25 + 0.75 * ao) * vis;
    vec3 amb = hemisphere(n) * (0.3 + 0.7 * ao);
    vec3 col = albedo * (sun + amb) + u_sun_color * spec * ao * vis;
    f_color = vec4(to_srgb(apply_fog(col, v_world)), 1.0);
}
#endif
