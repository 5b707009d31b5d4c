// Leaf transforms on the GPU by transform feedback: one point per leaf, no
// rasterising; the output rows are the instance rows the leaf draw reads
// (and what the tests compare with the CPU).
#ifdef VERTEX_SHADER
#include "flutter.glsl"
out vec4 out_row0;
out vec4 out_row1;
out vec4 out_row2;
void main() {
    leaf_matrix_rows(out_row0, out_row1, out_row2);
    gl_Position = vec4(0.0, 0.0, 0.0, 1.0);
}
#endif
