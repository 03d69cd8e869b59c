// The traversal order the BVH's walks share: children nearest first, leaves before subtrees,
// the farther subtree kept on a stack and dropped once the bound passes it. Internal to
// model/geometry.
#pragma once

#include <array>
#include <cstddef>

namespace gcray::geom {

// The indices of the four children whose key is below `limit`, nearest (smallest key) first;
// returns how many. An insertion sort: at most four, and usually one or two.
template <typename Key>
int nearest_first(const Key (&key)[4], Key limit, int (&order)[4]) {
    int n = 0;
    for (int k = 0; k < 4; ++k) {
        if (!(key[k] < limit))
            continue;
        int i = n++;
        for (; i > 0 && key[order[i - 1]] > key[k]; --i)
            order[i] = order[i - 1];
        order[i] = k;
    }
    return n;
}

// An ordered walk over 2-wide nodes (Bvh::WideNode: child[k] >= 0 an inner node, else leaf
// triangles [~child[k], ~child[k] + count[k])). key(w, k) is a lower bound on what child k of
// node w can give (infinity for nothing), bound() the current best, which leaf(first, count)
// may tighten. Needs the tree's depth below MaxDepth.
template <int MaxDepth, typename Node, typename KeyFn, typename BoundFn, typename LeafFn>
void walk_two_wide(const Node* nodes, KeyFn key, BoundFn bound, LeafFn leaf) {
    using Key = decltype(key(nodes[0], 0));
    struct Entry {
        int node;
        Key key;
    };
    std::array<Entry, MaxDepth + 1> stack;
    int top = 0;
    int node = 0;
    while (true) {
        const Node& w = nodes[node];
        const Key d[2] = {key(w, 0), key(w, 1)};
        const int near = d[1] < d[0] ? 1 : 0, far = 1 - near;
        // Leaves first: their triangles tighten the bound before any subtree is entered.
        for (const int k : {near, far})
            if (w.child[k] < 0 && d[k] < bound())
                leaf(~w.child[k], w.count[k]);
        const bool go_near = w.child[near] >= 0 && d[near] < bound();
        const bool go_far = w.child[far] >= 0 && d[far] < bound();
        if (go_near) {
            if (go_far)
                stack[static_cast<std::size_t>(top++)] = {w.child[far], d[far]};
            node = w.child[near];
            continue;
        }
        if (go_far) {
            node = w.child[far];
            continue;
        }
        node = -1;
        while (top > 0) {
            const Entry e = stack[static_cast<std::size_t>(--top)];
            if (e.key < bound()) {
                node = e.node;
                break;
            }
        }
        if (node < 0)
            break;
    }
}

} // namespace gcray::geom
