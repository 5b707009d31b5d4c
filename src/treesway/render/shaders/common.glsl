// Shared by every shader: per-branch data textures, a sun (directional light)
// with its shadow map, a sky/ground hemisphere ambient, distance fog toward the
// horizon colour and the level-of-detail crossfade. Included by the others.
uniform vec3 u_light_dir;    // unit vector toward the sun, world
uniform vec3 u_sun_color;
uniform vec3 u_sky_zenith;
uniform vec3 u_sky_horizon;
uniform vec3 u_ground_color;
uniform vec3 u_eye;          // camera position, world, m
uniform float u_fog_start;   // m
uniform float u_fog_end;     // m

vec3 hemisphere(vec3 n) {
    float h = clamp(n.y * 0.5 + 0.5, 0.0, 1.0);
    return mix(u_ground_color * 0.9, mix(u_sky_horizon, u_sky_zenith, 0.5), h);
}

float fog_amount(vec3 world) {
    return smoothstep(u_fog_start, u_fog_end, length(world - u_eye));
}

vec3 apply_fog(vec3 col, vec3 world) {
    return mix(col, u_sky_horizon, fog_amount(world));
}

float hash21(vec2 p) {
    p = fract(p * vec2(123.34, 456.21));
    p += dot(p, p + 45.32);
    return fract(p.x * p.y);
}

float vnoise(vec2 p) {
    vec2 i = floor(p);
    vec2 f = fract(p);
    vec2 u = f * f * (3.0 - 2.0 * f);
    float a = hash21(i);
    float b = hash21(i + vec2(1.0, 0.0));
    float c = hash21(i + vec2(0.0, 1.0));
    float d = hash21(i + vec2(1.0, 1.0));
    return mix(mix(a, b, u.x), mix(c, d, u.x), u.y);
}

// A broadleaf's underside against its top: paler, less yellow (leaf.glsl's back faces).
const vec3 UNDERSIDE_TINT = vec3(1.08, 1.12, 0.85);
// The wind sheen (treesway.render.sheen): the colour a gust turns foliage
// toward, the underside's, greyed by SHEEN_GREY toward its own luminance and
// lightened SHEEN_LIFT times (the turned-up undersides also face the sky).
const float SHEEN_GREY = 0.35;
const float SHEEN_LIFT = 2.0;
vec3 sheen_albedo(vec3 albedo) {
    vec3 u = albedo * UNDERSIDE_TINT;
    return mix(u, vec3(dot(u, vec3(0.2126, 0.7152, 0.0722))), SHEEN_GREY) * SHEEN_LIFT;
}

vec3 to_srgb(vec3 c) {
    // filmic-ish tone curve then gamma 2.2
    c = c / (1.0 + 0.15 * c);
    return pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2));
}

// Texel k (of `texels`) of branch `b` in a BranchTexture (treesway.render.gl):
// branches are laid out left to right, textureSize.x / texels per row.
vec4 branch_texel(sampler2D tex, int b, int k, int texels) {
    int per_row = textureSize(tex, 0).x / texels;
    return texelFetch(tex, ivec2(texels * (b % per_row) + k, b / per_row), 0);
}

// The three rows of branch b's world-from-local matrix.
void bone_rows(sampler2D bones, int b, out vec4 r0, out vec4 r1, out vec4 r2) {
    int per_row = textureSize(bones, 0).x / 3;
    ivec2 at = ivec2(3 * (b % per_row), b / per_row);
    r0 = texelFetch(bones, at, 0);
    r1 = texelFetch(bones, at + ivec2(1, 0), 0);
    r2 = texelFetch(bones, at + ivec2(2, 0), 0);
}

uniform mat4 u_light_view_proj;        // world -> the sun's clip space (orthographic)
uniform float u_shadow_texel_m;        // one shadow-map texel in the world, m

// Where `world` falls in the shadow map (x, y, depth in 0..1), for a surface
// with normal n (toward the light for a two-sided surface), pushed off by a
// few texels and `bias_m` metres toward the sun against self-shadowing. The
// sun's projection is affine, so this is computed per vertex and interpolated.
vec3 shadow_coord(vec3 world, vec3 n, float bias_m) {
    vec3 p = world + n * (1.5 * u_shadow_texel_m) + u_light_dir * (bias_m + 2.0 * u_shadow_texel_m);
    vec4 q = u_light_view_proj * vec4(p, 1.0);
    return q.xyz / q.w * 0.5 + 0.5;
}

uniform sampler2DShadow u_shadow_map;  // the sun's depth, compare mode on
uniform int u_shadows;                 // 1: look the shadow map up; 0: no cast shadows
uniform int u_shadow_pass;             // 1 while drawing into the shadow map (depth only)

// One 2x2 filtered depth comparison at shadow-map coordinates s, in any stage.
float sun_visibility_vs(vec3 s) {
    if (u_shadows == 0) return 1.0;
    if (s.x <= 0.0 || s.x >= 1.0 || s.y <= 0.0 || s.y >= 1.0 || s.z >= 1.0) return 1.0;
    return textureLod(u_shadow_map, s, 0.0);
}

#ifdef FRAGMENT_SHADER
uniform vec2 u_shadow_step;            // 0.6 shadow-map texels, in texture coordinates
uniform float u_fade;                  // level of detail of this tree: 0 detailed .. 1 coarse
uniform int u_coarse;                  // 1: this draw is the tree's coarse version

// Share of the sun reaching a point at shadow-map coordinates s
// (shadow_coord): 4 taps of 2x2 filtered depth comparisons.
float sun_visibility(vec3 s) {
    if (u_shadows == 0) return 1.0;
    if (s.x <= 0.0 || s.x >= 1.0 || s.y <= 0.0 || s.y >= 1.0 || s.z >= 1.0) return 1.0;
    vec2 o = u_shadow_step;
    float lit = texture(u_shadow_map, vec3(s.xy - o, s.z)) + texture(u_shadow_map, vec3(s.xy + o, s.z))
              + texture(u_shadow_map, vec3(s.x - o.x, s.y + o.y, s.z))
              + texture(u_shadow_map, vec3(s.x + o.x, s.y - o.y, s.z));
    return 0.25 * lit;
}

// Interleaved gradient noise: a screen-fixed threshold in [0, 1) per pixel.
float dither() {
    return fract(52.9829189 * fract(dot(gl_FragCoord.xy, vec2(0.06711056, 0.00583715))));
}

// The detailed and the coarse version of a tree in its transition band share
// the pixels: the detailed one keeps those whose threshold is >= u_fade, the
// coarse one the others, so a tree dissolves from one into the other.
bool lod_hidden() {
    if (u_fade <= 0.0) return u_coarse == 1;
    if (u_fade >= 1.0) return u_coarse == 0;
    return (dither() < u_fade) != (u_coarse == 1);
}
#endif
