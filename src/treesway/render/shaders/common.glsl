// Shared lighting: a sun (directional light), a sky/ground hemisphere ambient
// and distance fog toward the horizon colour. Included by the other shaders.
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

vec3 apply_fog(vec3 col, vec3 world) {
    float d = length(world - u_eye);
    float f = smoothstep(u_fog_start, u_fog_end, d);
    return mix(col, u_sky_horizon, f);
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

vec3 to_srgb(vec3 c) {
    // filmic-ish tone curve then gamma 2.2
    c = c / (1.0 + 0.15 * c);
    return pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2));
}
