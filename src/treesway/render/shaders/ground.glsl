// Ground: a large disc at y = 0 with grass colour variation, a soft crown
// shadow (an ellipse projected along the light) and fog to the horizon.
#ifdef VERTEX_SHADER
uniform mat4 u_view_proj;
uniform float u_radius;
in vec2 in_xz;
out vec3 v_world;
void main() {
    v_world = vec3(in_xz.x * u_radius, 0.0, in_xz.y * u_radius);
    gl_Position = u_view_proj * vec4(v_world, 1.0);
}
#endif

#ifdef FRAGMENT_SHADER
uniform vec3 u_crown_center;   // world, m
uniform vec3 u_crown_radius;   // half extents, m
uniform float u_shadow_strength;
uniform vec2 u_trunk_xz;
uniform float u_trunk_radius;
in vec3 v_world;
out vec4 f_color;
void main() {
    vec2 p = v_world.xz;
    float g = vnoise(p * 0.45) * 0.45 + vnoise(p * 2.3) * 0.3 + vnoise(p * 9.0) * 0.25;
    vec3 albedo = u_ground_color * (0.78 + 0.44 * g);
    albedo = mix(albedo, albedo * vec3(1.35, 1.15, 0.7), smoothstep(0.45, 0.9, vnoise(p * 0.18 + 11.0)) * 0.5);
    // crown shadow: where the ray toward the sun passes through the crown ellipsoid
    vec3 L = u_light_dir;
    vec3 o = (v_world - u_crown_center) / u_crown_radius;
    vec3 dl = L / u_crown_radius;
    float A = dot(dl, dl);
    float B = dot(o, dl);
    float C = dot(o, o) - 1.0;
    float disc = B * B - A * C;
    float chord = disc > 0.0 ? sqrt(disc) / A : 0.0;   // half the path length in the crown (scaled)
    float sh = clamp(chord / (length(u_crown_radius) * 0.45), 0.0, 1.0);
    sh = smoothstep(0.0, 1.0, sh) * u_shadow_strength * (0.7 + 0.3 * vnoise(p * 2.2));
    // trunk contact shadow
    float dt = length(p - u_trunk_xz) / max(u_trunk_radius, 1e-3);
    float contact = 0.5 * exp(-dt * 0.35);
    float lit = (1.0 - sh) * (1.0 - contact);
    vec3 col = albedo * (u_sun_color * max(L.y, 0.0) * lit + hemisphere(vec3(0.0, 1.0, 0.0)) * (0.7 + 0.3 * lit));
    f_color = vec4(to_srgb(apply_fog(col, v_world)), 1.0);
}
#endif
