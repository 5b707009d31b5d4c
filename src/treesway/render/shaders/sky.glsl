// Sky: a full-screen triangle behind everything; gradient by view ray height
// with a soft glow around the sun.
#ifdef VERTEX_SHADER
out vec2 v_ndc;
void main() {
    vec2 p = vec2((gl_VertexID == 1) ? 3.0 : -1.0, (gl_VertexID == 2) ? 3.0 : -1.0);
    v_ndc = p;
    gl_Position = vec4(p, 1.0, 1.0);
}
#endif

#ifdef FRAGMENT_SHADER
uniform mat4 u_inv_view_proj;
in vec2 v_ndc;
out vec4 f_color;
void main() {
    vec4 a = u_inv_view_proj * vec4(v_ndc, -1.0, 1.0);
    vec4 b = u_inv_view_proj * vec4(v_ndc, 1.0, 1.0);
    vec3 d = normalize(b.xyz / b.w - a.xyz / a.w);
    float h = clamp(d.y, -0.1, 1.0);
    vec3 col = mix(u_sky_horizon, u_sky_zenith, pow(max(h, 0.0), 0.55));
    float s = max(dot(d, u_light_dir), 0.0);
    col += u_sun_color * (pow(s, 600.0) * 3.0 + pow(s, 12.0) * 0.12);
    // a few soft clouds high up
    if (d.y > 0.02) {
        vec2 c = d.xz / (d.y + 0.15) * 1.6;
        float cl = vnoise(c) * 0.6 + vnoise(c * 2.7) * 0.4;
        col = mix(col, vec3(1.0), smoothstep(0.62, 0.85, cl) * 0.45 * smoothstep(0.02, 0.25, d.y));
    }
    f_color = vec4(to_srgb(col), 1.0);
}
#endif
