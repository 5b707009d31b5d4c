// Leaf-cluster cards: the coarse leaves of a far tree. One point sprite per
// card (the leaf clusters of a few neighbouring terminal branches), facing
// the camera (or the sun, in the shadow pass), carried by a branch's animated
// transform, so the clusters sway with their branches; the image turns a
// little as the branch swings across the view. Textured from an atlas of
// cluster images (treesway.render.lod: shade, normal, coverage), cut out by
// alpha test. Lit once per card (a normal out of the crown's middle, the
// shadow map at the card's centre), so the fragment work is a texture read.
// With WIND_SHEEN defined, the card pales by its branch's wind sheen.
#ifdef VERTEX_SHADER
const float CARD_SHADOW_BIAS = 0.5;  // toward the sun, in card radii: clear of its own disc in the map
uniform mat4 u_view_proj;
uniform sampler2D u_bones;     // BranchTexture: rows of world-from-branch
uniform vec3 u_cam_right;      // the view's right and up in the world
uniform vec3 u_cam_up;
uniform float u_point_scale;   // pixels per metre at clip w = 1
#ifdef WIND_SHEEN
uniform sampler2D u_sheen;     // BranchTexture: 1 R32F texel per branch, the wind sheen 0..1
#endif
in float in_bone;              // the branch that carries the card
in vec3 in_centre;             // card centre in the branch frame, m
in float in_radius;            // card radius, m
in vec4 in_tint;               // rgb mean leaf albedo, a = ambient occlusion
in float in_shape;             // leaf outline code: the atlas tile
in vec2 in_turn;               // (cos, sin) of the image's turn on the card
in vec3 in_rest_axis;          // the branch's rest axis, world
in vec3 in_crown_normal;       // lighting normal, world
in float in_sun;               // share of the sun its own crown lets through
flat out vec3 v_albedo;
flat out vec3 v_light;         // sun and sky light on the card
flat out float v_fog;
flat out vec3 v_tile;          // atlas tile: (first u, width, shape)
flat out vec2 v_turn;          // (cos, sin) of the image's turn
flat out vec2 v_sun2;          // the sun's direction in card coordinates, halved
flat out vec2 v_seed;          // the card's own hash seed (its image's turn at rest: fixed)
flat out float v_px;           // the card's width on screen, pixels
void main() {
    int b = int(in_bone + 0.5);
    vec4 r0, r1, r2;
    bone_rows(u_bones, b, r0, r1, r2);
    vec4 p = vec4(in_centre, 1.0);
    vec3 centre = vec3(dot(r0, p), dot(r1, p), dot(r2, p));
    gl_Position = u_view_proj * vec4(centre, 1.0);
    gl_PointSize = clamp(2.0 * in_radius * u_point_scale / gl_Position.w, 1.0, 255.0);
    // swing: about the angle between the rest and the current axis on screen
    vec3 axis = vec3(r0.y, r1.y, r2.y);
    vec2 a = vec2(dot(in_rest_axis, u_cam_right), dot(in_rest_axis, u_cam_up));
    vec2 c = vec2(dot(axis, u_cam_right), dot(axis, u_cam_up));
    float s = clamp((a.x * c.y - a.y * c.x) / max(length(a) * length(c), 0.05), -0.6, 0.6);
    vec2 w = vec2(sqrt(1.0 - s * s), s);
    v_turn = vec2(in_turn.x * w.x - in_turn.y * w.y, in_turn.y * w.x + in_turn.x * w.y);
    v_tile = vec3(in_shape / 3.0, 1.0 / 3.0, in_shape);
    v_seed = in_turn;
    v_px = gl_PointSize;
    if (u_shadow_pass == 1) return;
    vec3 n = normalize(in_crown_normal + vec3(0.0, 0.6, 0.0));   // a crown is lit as a rounded whole
    float ndl = dot(n, u_light_dir);
    float vis = sun_visibility_vs(shadow_coord(centre, ndl < 0.0 ? -n : n, CARD_SHADOW_BIAS * in_radius));
    if (u_shadows == 1) vis *= in_sun;   // its own crown's shade: other trees' comes from the map
    float ao = in_tint.a;
    vec3 sun = u_sun_color * (max(ndl, 0.0) + max(-ndl, 0.0) * 0.55 * vec3(0.9, 1.0, 0.45)) * (0.25 + 0.75 * ao);
    v_light = sun * vis + hemisphere(n) * (0.3 + 0.7 * ao);
    v_albedo = in_tint.rgb;
    if (in_shape > 1.5) v_albedo = mix(v_albedo, vec3(0.16, 0.11, 0.06), 0.12);   // a conifer shoot's twigs
#ifdef WIND_SHEEN
    float sheen = branch_texel(u_sheen, b, 0, 1).r;
    if (sheen > 0.0) v_albedo = mix(v_albedo, sheen_albedo(in_tint.rgb), sheen);   // a gust turns the leaves up
#endif
    v_fog = fog_amount(centre);
    v_sun2 = 0.5 * vec2(dot(u_light_dir, u_cam_right), dot(u_light_dir, u_cam_up));
}
#endif

#ifdef FRAGMENT_SHADER
uniform sampler2D u_cluster;   // the cluster atlas: r shade, gb normal (x, y) * 0.5 + 0.5, a coverage
uniform int u_atlas_row;       // 0 the nearer cards' images, 1 the farther cards'
flat in vec3 v_albedo;
flat in vec3 v_light;
flat in float v_fog;
flat in vec3 v_tile;
flat in vec2 v_turn;
flat in vec2 v_sun2;
flat in vec2 v_seed;
flat in float v_px;
out vec4 f_color;
void main() {
    vec2 pc = vec2(gl_PointCoord.x * 2.0 - 1.0, 1.0 - gl_PointCoord.y * 2.0);   // card coords, y up
    vec2 q = vec2(v_turn.x * pc.x + v_turn.y * pc.y, -v_turn.y * pc.x + v_turn.x * pc.y);  // image coords
    if (dot(q, q) > 1.0) discard;
    vec2 uv = q * 0.5 + 0.5;
    // (the atlas' first row of texels is the images' top: v runs down the image)
    vec2 at = vec2(v_tile.x + v_tile.y * clamp(uv.x, 0.004, 0.996),
                   0.5 * (float(u_atlas_row) + clamp(1.0 - uv.y, 0.004, 0.996)));
    vec4 tx = texture(u_cluster, at);
    // Hashed alpha test (Wyman & McGuire 2017): a texel's alpha is the share of it that leaves cover,
    // and it passes against a threshold hashed per cell of about a pixel, fixed in the card's image
    // (its seed the card's own, constant): a card drawn small keeps its coverage in holes and a ragged
    // edge instead of turning into a disc. Drawn near life size (a texel a pixel or larger), the plain
    // test at a half. (Texels per pixel from the sprite's size, not derivatives: after a discard.)
    float tile = float(textureSize(u_cluster, 0).y) * 0.5;   // an image's texels across (two rows)
    float lev = log2(max(tile / max(v_px, 1.0), 1.0));
    vec2 cell = floor(uv * tile / exp2(floor(lev)));
    float thr = mix(0.5, 0.03 + 0.94 * hash21(cell + 17.0 * v_seed + floor(lev) * 3.1),
                    clamp(lev - 0.5, 0.0, 1.0));
    if (tx.a < thr) discard;
    if (lod_hidden()) discard;
    if (u_shadow_pass == 1) { f_color = vec4(1.0); return; }
    // the texel's leaf faces the sun more or less: turn its normal back to card coordinates
    vec2 nq = tx.gb * 2.0 - 1.0;
    vec2 nc = vec2(v_turn.x * nq.x - v_turn.y * nq.y, v_turn.y * nq.x + v_turn.x * nq.y);
    float lit = (0.5 + 0.75 * tx.r) * (1.0 + 1.4 * dot(nc, v_sun2));
    vec3 col = v_albedo * v_light * lit;
    f_color = vec4(to_srgb(mix(col, u_sky_horizon, v_fog)), 1.0);
}
#endif
