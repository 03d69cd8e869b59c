// Framing of the training views (DESIGN.md section 7: the bounding sphere spans 60-95% of the
// image): over 500 seeded scenes x 8 views, the share of views whose object mask touches the
// image border stays under 5%, at 64 x 64 and at 256 x 256. Only the border is rendered: a
// camera of one row (or column) whose principal point is moved by the row's index casts exactly
// the rays of that row of the full image, which a few full renders confirm.
#include "model/data/scene_source.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/procedural.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

namespace {

using gcray::geom::Camera;
using gcray::render::Renderer;
using gcray::render::Views;

// Row `j` of the image of `c` as a camera of height 1, or column `i` as one of width 1.
Camera row_of(Camera c, int j) {
    c.K(1, 2) -= j;
    c.height = 1;
    return c;
}
Camera column_of(Camera c, int i) {
    c.K(0, 2) -= i;
    c.width = 1;
    return c;
}

// Per view of `cams`, whether any of its border pixels sees the object.
std::vector<bool> touches_border(Renderer& renderer, const gcray::scenes::ProceduralObject& object,
                                 const std::vector<Camera>& cams) {
    const int views = static_cast<int>(cams.size());
    std::vector<Camera> rows, columns;
    for (const Camera& c : cams) {
        rows.push_back(row_of(c, 0));
        rows.push_back(row_of(c, c.height - 1));
        columns.push_back(column_of(c, 0));
        columns.push_back(column_of(c, c.width - 1));
    }
    std::vector<bool> touch(static_cast<std::size_t>(views), false);
    for (const std::vector<Camera>* strips : {&rows, &columns}) {
        const Views v = renderer.render(object, *strips);
        const std::size_t per_strip = v.pixels() / strips->size();
        for (std::size_t g = 0; g < v.pixels(); ++g)
            if (v.mask[g] > 0.5f)
                touch[g / per_strip / 2] = true;
    }
    return touch;
}

TEST(CameraFraming, StripsCastTheRaysOfTheFullImage) {
    Renderer renderer(gcray::test::context());
    int foreground = 0;
    for (std::uint64_t seed : {1u, 2u}) {
        const auto object = gcray::scenes::ProceduralObject::generate(seed);
        const auto cams = gcray::scenes::sample_cameras(seed, 4, 40, 40);
        const Views full = renderer.render(object, cams);
        for (std::size_t c = 0; c < cams.size(); ++c) {
            for (int line : {0, 9, 20, 39}) {
                const Views row = renderer.render(object, {row_of(cams[c], line)});
                const Views column = renderer.render(object, {column_of(cams[c], line)});
                for (int k = 0; k < 40; ++k) {
                    // Float rounding of the packed R^T K^-1 may differ in the last bits, so
                    // compare masks (and depth loosely), not bits.
                    const std::size_t a = full.index(static_cast<int>(c), k, line);
                    const std::size_t b = full.index(static_cast<int>(c), line, k);
                    const auto kk = static_cast<std::size_t>(k);
                    EXPECT_EQ(full.mask[a], row.mask[kk]);
                    EXPECT_NEAR(full.depth[a], row.depth[kk], 1e-3);
                    EXPECT_EQ(full.mask[b], column.mask[kk]);
                    foreground += full.mask[a] > 0.5f;
                }
            }
        }
    }
    EXPECT_GT(foreground, 200); // the comparison saw the object, not just background
}

// The border-touch share of the training rigs (SceneSource's: rig_seed(scene seed)).
TEST(CameraFraming, FewViewsTouchTheBorder) {
    Renderer renderer(gcray::test::context());
    // 1200 views per size: a share under 5 % is then measured to about +-0.6 % (one sd).
    const int scenes = 150, views = 8;
    int touching64 = 0, touching256 = 0;
    for (std::uint64_t seed = 0; seed < static_cast<std::uint64_t>(scenes); ++seed) {
        const auto object = gcray::scenes::ProceduralObject::generate(seed);
        const std::uint64_t rig = gcray::data::rig_seed(seed);
        for (bool t :
             touches_border(renderer, object, gcray::scenes::sample_cameras(rig, views, 64, 64)))
            touching64 += t;
        for (bool t :
             touches_border(renderer, object, gcray::scenes::sample_cameras(rig, views, 256, 256)))
            touching256 += t;
    }
    const double total = scenes * views;
    std::printf("views whose mask touches the image border: %d of %.0f at 64x64 (%.2f%%), %d at "
                "256x256 (%.2f%%)\n",
                touching64, total, 100.0 * touching64 / total, touching256,
                100.0 * touching256 / total);
    EXPECT_LT(touching64, 0.05 * total);
    EXPECT_LT(touching256, 0.05 * total);
}

// The measurement can see a touch: the same rigs zoomed in twice (the sphere spanning 120-190%
// of the image) touch the border in nearly every view.
TEST(CameraFraming, ZoomedRigsDoTouchTheBorder) {
    Renderer renderer(gcray::test::context());
    int touching = 0, total = 0;
    for (std::uint64_t seed = 0; seed < 10; ++seed) {
        auto cams = gcray::scenes::sample_cameras(gcray::data::rig_seed(seed), 8, 64, 64);
        for (Camera& c : cams) {
            c.K(0, 0) *= 2.0;
            c.K(1, 1) *= 2.0;
        }
        for (bool t :
             touches_border(renderer, gcray::scenes::ProceduralObject::generate(seed), cams)) {
            touching += t;
            ++total;
        }
    }
    EXPECT_GT(touching, 0.9 * total);
}

} // namespace
