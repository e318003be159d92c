#version 460
// The colouring by deviation from a design: for each query point (a
// pixel's visible point), the slot of the design triangle nearest it —
// cast_cpu::design's Design::closest_slot on the device, one invocation a
// point, without neighbours' hints. The tree is that of the host
// (Design::device_tree): the root, then each inner node's two children
// side by side (pair p at nodes 1 + 2p), boxes in f32; the triangles'
// corners and plane normals in f64, by slot. The host turns each slot into
// the signed distance (Design::closest_at), so the answer is the host's
// wherever the device finds the same nearest distance.
#extension GL_EXT_scalar_block_layout : require

layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;

#include "design.glsl"

layout(scalar, set = 0, binding = 0) readonly buffer Nodes { Node node[]; };
layout(scalar, set = 0, binding = 1) readonly buffer Corners { double corner[]; };
layout(scalar, set = 0, binding = 2) readonly buffer Planes { double plane[]; };
layout(scalar, set = 0, binding = 3) readonly buffer Points { double point[]; };
layout(scalar, set = 0, binding = 4) writeonly buffer Slots { uint slot[]; };

// gpu::DesignPush.
layout(push_constant) uniform Push {
    uint points;
} pc;

// A slot of none (an empty design), and the answer "the host's": the
// stack ran out (a tree deeper than STACK; abi::layout).
const uint SLOT_NONE = 0xffffffffu;
#define DESIGN_SLOT_HOST 0xfffffffeu
const int STACK = 256;

// Squared distance of f32 point p to node n's box, in f32.
float box_d2(Node n, vec3 p) {
    vec3 d = max(max(n.lo - p, p - n.hi), vec3(0.0));
    return dot(d, d);
}

dvec3 corner_of(uint k, uint v) {
    uint o = 9u * k + 3u * v;
    return dvec3(corner[o], corner[o + 1u], corner[o + 2u]);
}

// cast_cpu::design::on_segment: the point of segment a–b nearest p.
dvec3 on_segment(dvec3 p, dvec3 a, dvec3 b) {
    dvec3 ab = b - a;
    double l = dot(ab, ab);
    double s = l > 0.0 ? clamp(dot(p - a, ab) / l, 0.0, 1.0) : 0.0;
    return a + ab * s;
}

// cast_cpu::design::on_triangle: the point of triangle k nearest p
// (Voronoi regions of the corners, then of the edges, else the face).
dvec3 on_triangle(dvec3 p, uint k) {
    dvec3 a = corner_of(k, 0u), b = corner_of(k, 1u), c = corner_of(k, 2u);
    dvec3 ab = b - a, ac = c - a, ap = p - a;
    double d1 = dot(ab, ap), d2 = dot(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) {
        return a;
    }
    dvec3 bp = p - b;
    double d3 = dot(ab, bp), d4 = dot(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) {
        return b;
    }
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        return a + ab * (d1 / (d1 - d3));
    }
    dvec3 cp = p - c;
    double d5 = dot(ab, cp), d6 = dot(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) {
        return c;
    }
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        return a + ac * (d2 / (d2 - d6));
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0) {
        double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    double sum = va + vb + vc;
    // Not positive (or NaN), or infinite.
    if (!(sum > 0.0) || isinf(sum)) {
        // A sliver the regions cannot tell apart: its nearest edge.
        dvec3 t[3] = dvec3[3](a, b, c);
        dvec3 best = a;
        double bd = double(uintBitsToFloat(0x7f800000u));
        for (int e = 0; e < 3; e++) {
            dvec3 q = on_segment(p, t[e], t[(e + 1) % 3]);
            double d = dot(p - q, p - q);
            if (d < bd) {
                best = q;
                bd = d;
            }
        }
        return best;
    }
    double v = vb / sum, w = vc / sum;
    return a + ab * v + ac * w;
}

// Triangle k against the best so far (Design::closest_slot's `test`):
// skipped where its plane is farther than the best, else taken where
// nearer, the box bound then grown by f32's rounding and arithmetic.
void try_triangle(dvec3 p, uint k, double slack, inout uint best, inout double best_d2,
                  inout float bound) {
    dvec3 pl = dvec3(plane[3u * k], plane[3u * k + 1u], plane[3u * k + 2u]);
    // The triangle's plane is no nearer than the triangle.
    double h = dot(p - corner_of(k, 0u), pl);
    if (best != SLOT_NONE && h * h > best_d2) {
        return;
    }
    dvec3 q = on_triangle(p, k);
    double d = dot(p - q, p - q);
    if (best == SLOT_NONE || d < best_d2) {
        best_d2 = d;
        best = k;
        double grown = (sqrt(d) + slack) * (1.0 + 1e-6);
        bound = float(grown * grown) * (1.0 + 1e-6);
    }
}

void main() {
    // Rows of at most 65 535 work groups (Gpu::design_slots).
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * 64u;
    if (i >= pc.points) {
        return;
    }
    dvec3 p = dvec3(point[3u * i], point[3u * i + 1u], point[3u * i + 2u]);
    // Boxes tested in f32 against p rounded to f32, skipped only beyond
    // the best distance grown by that rounding and f32's arithmetic (as
    // the host's query).
    vec3 pf = vec3(p);
    double slack = max(abs(p.x), max(abs(p.y), abs(p.z))) * 1.1920928955078125e-7;
    float inf = uintBitsToFloat(0x7f800000u);
    float bound = inf;
    double best_d2 = 0.0;
    uint best = SLOT_NONE;
    // A first bound without a stack: down the nearer child to a leaf, its
    // triangles tested (the search below then pushes only the siblings
    // within it: a tree far deeper than the stack — obvhs's reach
    // hundreds of levels — keeps the stack short).
    {
        Node n = node[0];
        while (n.count == 0u) {
            uint l = 1u + 2u * n.first;
            n = box_d2(node[l], pf) <= box_d2(node[l + 1u], pf) ? node[l] : node[l + 1u];
        }
        for (uint k = n.first; k < n.first + n.count; k++) {
            try_triangle(p, k, slack, best, best_d2, bound);
        }
    }
    uint stack_node[STACK];
    float stack_d2[STACK];
    int sp = 1;
    stack_node[0] = 0u;
    stack_d2[0] = box_d2(node[0], pf);
    while (sp > 0) {
        sp--;
        float d2 = stack_d2[sp];
        if (d2 > bound) {
            continue;
        }
        Node n = node[stack_node[sp]];
        if (n.count > 0u) {
            for (uint k = n.first; k < n.first + n.count; k++) {
                try_triangle(p, k, slack, best, best_d2, bound);
            }
            continue;
        }
        uint l = 1u + 2u * n.first;
        float dl = box_d2(node[l], pf), dr = box_d2(node[l + 1u], pf);
        // The nearer child on top, so that it is searched first.
        uint near = dl <= dr ? l : l + 1u, far = dl <= dr ? l + 1u : l;
        float dn = min(dl, dr), df = max(dl, dr);
        if (sp + 2 > STACK) {
            best = DESIGN_SLOT_HOST;
            break;
        }
        if (df <= bound) {
            stack_node[sp] = far;
            stack_d2[sp] = df;
            sp++;
        }
        if (dn <= bound) {
            stack_node[sp] = near;
            stack_d2[sp] = dn;
            sp++;
        }
    }
    slot[i] = best;
}
