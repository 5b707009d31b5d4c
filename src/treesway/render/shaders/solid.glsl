// Plain lit geometry with one model matrix: the wind arrow.
#ifdef VERTEX_SHADER
uniform mat4 u_view_proj;
uniform mat4 u_model;
in vec3 in_pos;
in vec3 in_normal;
out vec3 v_world;
out vec3 v_normal;
void main() {
    vec4 w = u_model * vec4(in_pos, 1.0);
    v_world = w.xyz;
    v_normal = mat3(u_model) * in_normal;
    gl_Position = u_view_proj * w;
}
#endif

#ifdef FRAGMENT_SHADER
uniform vec3 u_color;
in vec3 v_world;
in vec3 v_normal;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    float ndl = max(dot(n, u_light_dir), 0.0);
    vec3 view = normalize(u_eye - v_world);
    float spec = pow(max(dot(n, normalize(view + u_light_dir)), 0.0), 40.0) * 0.35;
    vec3 col = u_color * (u_sun_color * ndl + hemisphere(n) * 0.8) + u_sun_color * spec;
    f_color = vec4(to_srgb(col), 1.0);
}
#endif
