// The shapes the row-wise layer tests (layernorm, softmax) share: every row count in
// {1, 3, 37, 257} with every row length in {1, 5, 64, 129, 768}, so most are multiples of no
// work-group size, plus the longer rows each test adds for its own kernel's tiling.
#pragma once

#include <initializer_list>
#include <vector>

namespace gcray::test {

struct RowShape {
    int rows, cols;
};

inline std::vector<RowShape> row_shapes(std::initializer_list<RowShape> extra) {
    std::vector<RowShape> v;
    for (const int r : {1, 3, 37, 257})
        for (const int c : {1, 5, 64, 129, 768})
            v.push_back({r, c});
    v.insert(v.end(), extra.begin(), extra.end());
    return v;
}

} // namespace gcray::test
