// Bark: a skinned tube. Each vertex sits in the local frame of one branch
// ("bone") and is placed by that branch's animated transform, read from a
// float texture (3 rows of the 4x4 world-from-local matrix per branch).
#ifdef VERTEX_SHADER
uniform mat4 u_view_proj;
uniform sampler2D u_bones;   // (3, n_branch) RGBA32F, rows of world-from-local
in vec3 in_pos;              // local position, m
in vec3 in_normal;           // local normal
in vec2 in_bark;             // (around, along) in metres
in float in_bone;
in float in_shade;           // ambient occlusion factor 0..1
in vec3 in_bark_color;       // bark albedo of the tree's species, linear RGB
out vec3 v_world;
out vec3 v_normal;
out vec2 v_bark;
out float v_shade;
out vec3 v_bark_color;
void main() {
    int b = int(in_bone + 0.5);
    vec4 r0 = texelFetch(u_bones, ivec2(0, b), 0);
    vec4 r1 = texelFetch(u_bones, ivec2(1, b), 0);
    vec4 r2 = texelFetch(u_bones, ivec2(2, b), 0);
    vec4 p = vec4(in_pos, 1.0);
    v_world = vec3(dot(r0, p), dot(r1, p), dot(r2, p));
    vec3 n = in_normal;
    v_normal = vec3(dot(r0.xyz, n), dot(r1.xyz, n), dot(r2.xyz, n));
    v_bark = in_bark;
    v_shade = in_shade;
    v_bark_color = in_bark_color;
    gl_Position = u_view_proj * vec4(v_world, 1.0);
}
#endif

#ifdef FRAGMENT_SHADER
in vec3 v_bark_color;
in vec3 v_world;
in vec3 v_normal;
in vec2 v_bark;
in float v_shade;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    // bark: vertical furrows (stretched noise) and a little blotching
    vec2 q = vec2(v_bark.x * 55.0, v_bark.y * 7.0);
    float ridge = vnoise(q) * 0.65 + vnoise(q * 2.3 + 7.1) * 0.35;
    float furrow = smoothstep(0.25, 0.6, ridge);
    float blotch = vnoise(v_bark * vec2(9.0, 2.0) + 3.0);
    vec3 albedo = v_bark_color * (0.55 + 0.55 * furrow) * (0.85 + 0.3 * blotch);
    albedo = mix(albedo, vec3(0.33, 0.36, 0.24), 0.25 * smoothstep(0.6, 0.9, blotch)); // lichen
    float ndl = dot(n, u_light_dir);
    float diff = max(ndl, 0.0) * 0.8 + max(ndl + 0.3, 0.0) * 0.2;   // wrapped, softer terminator
    vec3 light = u_sun_color * diff * (0.35 + 0.65 * v_shade) + hemisphere(n) * (0.35 + 0.65 * v_shade);
    vec3 col = albedo * light * (0.8 + 0.2 * furrow);
    f_color = vec4(to_srgb(apply_fog(col, v_world)), 1.0);
}
#endif
