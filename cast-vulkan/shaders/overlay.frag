#version 460
// The overlay's fragments: depth-tested against the cast depth of their
// pixel (the contract: docs/CONVENTIONS.md depth), then by the depth attachment
// against each other.
#extension GL_EXT_scalar_block_layout : require
layout(std430, set = 0, binding = 3) readonly buffer DepthBuf { float cast_depth[]; };

layout(push_constant, std430) uniform OverlayParams {
    mat4 clip_from_world;
    vec4 eye;
    vec4 color;
    // x: the image width in pixels; y: the depth bias, the depth error of
    // an f32 hit distance (computed by the host for the view): a face of
    // the overlay that coincides with the cast surface (a tool's wall is
    // the wall it cut) shows the cast, without speckles.
    vec4 misc;
} pc;

layout(location = 0) in vec3 v_normal;
layout(location = 1) in vec3 v_to_eye;
layout(location = 0) out vec4 out_color;

void main() {
    uvec2 ij = uvec2(gl_FragCoord.xy);
    uint idx = ij.y * uint(pc.misc.x) + ij.x;
    if (gl_FragCoord.z >= cast_depth[idx] - pc.misc.y) {
        discard;
    }
    float g = abs(dot(normalize(v_normal), normalize(v_to_eye)));
    out_color = vec4(pc.color.rgb * (0.35 + 0.65 * g), 1.0);
}
