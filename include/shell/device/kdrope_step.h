/// The per-step arithmetic of the Kd-rope baseline (Popov et al. 2007), in the same C subset as
/// shell_step.h: node and leaf layouts, the descent to the leaf holding a voxel, and the rope to
/// follow out of a leaf.
///
/// Nodes are 8 bytes: meta = axis << 30 | position for an inner node (voxels with coordinate <
/// position go left; the right child follows the left one), or KDROPE_LEAF_AXIS << 30 | leaf index.
/// Leaves are 48 bytes (three 16-byte loads): the packed box, the attribute, and six ropes — for
/// each face (x-, x+, y-, y+, z-, z+) the deepest node containing all of the face's outside
/// neighbours, or KDROPE_NO_ROPE on the grid's boundary.
#ifndef SHELL_DEVICE_KDROPE_STEP_H
#define SHELL_DEVICE_KDROPE_STEP_H

#include "shell/device/shell_step.h"

#define KDROPE_LEAF_AXIS 3u
#define KDROPE_NO_ROPE 0xFFFFFFFFu
#define KDROPE_POSITION_MASK 0x3FFFFFFFu

typedef struct SHELL_ALIGN(8) {
    shell_u32 meta;
    shell_u32 left;
} kdrope_node;

typedef struct SHELL_ALIGN(16) {
    shell_u32 lo;
    shell_u32 hi;
    shell_u32 attribute;
    shell_u32 reserved;
    shell_u32 rope[6];
    shell_u32 padding[2];
} kdrope_leaf;

/// The first 16 bytes of a leaf: its box and attribute, what every leaf read needs; a rope is
/// read on its own, only the one a walk leaves by.
typedef struct {
    shell_u32 lo, hi, attribute;
} kdrope_head;

/// A walk reads at most this many leaves per region it visits: the region's own, and one more
/// per axis of an edge or corner exit (the face neighbour's rope leads on to the voxel).
#define KDROPE_READS_PER_REGION 4u

SHELL_FN kdrope_head kdrope_read_head(SHELL_GLOBAL const kdrope_leaf* leaves, shell_u32 leaf) {
    kdrope_head h;
#ifdef __OPENCL_C_VERSION__
    // One 16-byte load on a device.
    uint4 w = ((SHELL_GLOBAL const uint4*)leaves)[3 * leaf];
    h.lo = w.x;
    h.hi = w.y;
    h.attribute = w.z;
#else
    h.lo = leaves[leaf].lo;
    h.hi = leaves[leaf].hi;
    h.attribute = leaves[leaf].attribute;
#endif
    return h;
}

/// Descends from `node` to the leaf whose cell holds voxel (x,y,z); adds the nodes read to *reads.
SHELL_FN shell_u32 kdrope_descend(SHELL_GLOBAL const kdrope_node* nodes, shell_u32 node,
                                  shell_i32 x, shell_i32 y, shell_i32 z, shell_u32* reads) {
    for (;;) {
        kdrope_node n = nodes[node];
        *reads += 1;
        shell_u32 axis = n.meta >> 30;
        shell_i32 position = (shell_i32)(n.meta & KDROPE_POSITION_MASK);
        if (axis == KDROPE_LEAF_AXIS) return n.meta & KDROPE_POSITION_MASK;
        shell_i32 c = axis == 0u ? x : (axis == 1u ? y : z);
        node = n.left + (c < position ? 0u : 1u);
    }
}

/// The face of box b through which voxel (x,y,z), outside it, is reached: the first axis (x, y, z)
/// on which the voxel lies beyond the box.
SHELL_FN shell_i32 kdrope_face_towards(shell_box b, shell_i32 x, shell_i32 y, shell_i32 z) {
    if (x < b.lo_x) return 0;
    if (x > b.hi_x) return 1;
    if (y < b.lo_y) return 2;
    if (y > b.hi_y) return 3;
    return z < b.lo_z ? 4 : 5;
}

#endif
