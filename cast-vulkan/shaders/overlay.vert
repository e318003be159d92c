#version 460
// The overlay pass of the viewer: ordinary rasterised geometry (the tool of
// the last added volume, or --overlay FILE) drawn into the cast image.
// Positions are world coordinates; the matrix is the docs/CONVENTIONS.md camera's
// OpenGL projection × view, so gl_FragCoord.z is the cast's `depth`.
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;

layout(push_constant, std430) uniform OverlayParams {
    mat4 clip_from_world;
    vec4 eye;
    vec4 color;
    // x: the image width in pixels; y: the depth bias (see overlay.frag).
    vec4 misc;
} pc;

layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec3 v_to_eye;

void main() {
    v_normal = normal;
    v_to_eye = pc.eye.xyz - position;
    gl_Position = pc.clip_from_world * vec4(position, 1.0);
    // Vulkan clip space: y down, depth [0, 1]. The matrix is OpenGL's
    // (depth [-1, 1]): the window depth (z / w + 1) / 2 is the
    // docs/CONVENTIONS.md depth.
    gl_Position.y = -gl_Position.y;
    gl_Position.z = (gl_Position.z + gl_Position.w) * 0.5;
}
