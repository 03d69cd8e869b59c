// Solid textures on the device (kernels/render.cl solid_albedo): the sphere tracer and the mesh
// ray caster against the double host references for every texture kind, and the training
// views' fine-scale contrast (textured objects against uniform ones).
#include "model/data/scene_source.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "model/render/device_mesh.hpp"
#include "model/render/reference.hpp"
#include "model/render/reference_mesh.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/lighting.hpp"
#include "tests/model/test_render_fixtures.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

namespace {

using gcray::render::Renderer;
using gcray::render::RenderSettings;
using gcray::render::Views;
using gcray::scenes::ColourMode;
using gcray::scenes::ProceduralObject;
using gcray::scenes::SolidTexture;
using gcray::scenes::TextureKind;
using namespace gcray::render::testing;

const TextureKind kAllKinds[] = {TextureKind::Uniform, TextureKind::Noise, TextureKind::Marble,
                                 TextureKind::Cells,   TextureKind::Dots,  TextureKind::Grid};

// The first drawn texture of `kind` from seeds `seed`, `seed` + 1, ... (Uniform: a flat colour).
SolidTexture texture_of_kind(TextureKind kind, std::uint64_t seed) {
    if (kind == TextureKind::Uniform)
        return SolidTexture::uniform({0.7, 0.4, 0.2});
    for (;; ++seed) {
        const SolidTexture t = gcray::scenes::sample_solid_texture(seed);
        if (t.kind == kind)
            return t;
    }
}

// The tolerances of RenderSdf.MatchesHostReference (test_render.cpp): float and double marches
// stop at nearly the same point, so most pixels agree to float rounding; a pixel on a texture
// edge (a cell, dot or grid line; also a CSG seam) may take the other side's colour outright,
// allowed for 1% of them.
void expect_agreement(const Diff& d, const char* what) {
    std::printf("%-8s hits %5d, mask mismatches %d, rgb p95 %.2e p99 %.2e max %.2e\n", what,
                d.both_hit, d.mask_mismatches, Diff::quantile(d.rgb_errors, 0.95),
                Diff::quantile(d.rgb_errors, 0.99), d.max_rgb);
    EXPECT_GT(d.both_hit, 1000) << what;
    EXPECT_LE(d.mask_mismatches, d.both_hit / 200 + 2) << what;
    EXPECT_LE(Diff::quantile(d.rgb_errors, 0.95), 1e-4) << what;
    EXPECT_LE(Diff::quantile(d.rgb_errors, 0.99), 0.01) << what;
}

TEST(RenderTexture, SdfMatchesHostReferenceForEveryKind) {
    Renderer renderer(gcray::test::context());
    for (TextureKind kind : kAllKinds) {
        for (std::uint64_t seed : {3u, 40u}) {
            ProceduralObject object = ProceduralObject::generate(seed);
            object.colour_mode = ColourMode::Solid;
            object.texture = texture_of_kind(kind, seed);
            const auto cams = gcray::scenes::sample_cameras(seed, 2, 48, 48);
            const RenderSettings s = gcray::scenes::with_scene_lighting({}, seed);
            const Diff d = compare(renderer.render(object, cams, s),
                                   gcray::render::render_reference(object, cams, s));
            expect_agreement(d, gcray::scenes::texture_kind_name(kind));
        }
    }
}

// The colour modes from before the solid textures (no longer drawn by the generator, but valid)
// still render as the host reference does.
TEST(RenderTexture, OlderColourModesMatchHostReference) {
    Renderer renderer(gcray::test::context());
    for (ColourMode mode : {ColourMode::PerPart, ColourMode::Checker, ColourMode::Stripes}) {
        ProceduralObject object = ProceduralObject::generate(8);
        object.colour_mode = mode;
        const auto cams = gcray::scenes::sample_cameras(8, 3, 64, 64);
        const Diff d =
            compare(renderer.render(object, cams), gcray::render::render_reference(object, cams));
        expect_agreement(d, mode == ColourMode::PerPart   ? "per-part"
                            : mode == ColourMode::Checker ? "checker"
                                                          : "stripes");
    }
}

TEST(RenderTexture, MeshMatchesHostReferenceForEveryKind) {
    auto& ctx = gcray::test::context();
    Renderer renderer(ctx);
    const gcray::geom::TriangleMesh mesh = gcray::geom::icosphere(4, 0.9);
    const gcray::geom::Bvh bvh(mesh);
    const gcray::render::DeviceMesh device_mesh(ctx, mesh, bvh);
    const auto cams = gcray::scenes::sample_cameras(12, 3, 40, 40);
    for (TextureKind kind : kAllKinds) {
        RenderSettings s;
        s.mesh_texture = texture_of_kind(kind, 77);
        const Diff d = compare(renderer.render(device_mesh, cams, s),
                               gcray::render::render_reference(mesh, bvh, cams, s));
        expect_agreement(d, gcray::scenes::texture_kind_name(kind));
    }
    // No texture: the uniform albedo, as before textures existed.
    RenderSettings plain;
    const Views v = renderer.render(device_mesh, cams, plain);
    const std::size_t c = v.index(0, 20, 20);
    ASSERT_EQ(v.mask[c], 1.f);
    EXPECT_NEAR(v.rgb[3 * c] / v.rgb[3 * c + 1], 1.0, 1e-5); // grey 0.8: r = g
}

// Median |discrete Laplacian| of the luminance over pixels whose 4-neighbours are all foreground
// (so silhouettes do not count): shading alone varies slowly but for creases and CSG seams (a few
// pixels, which the median ignores), texture at the pixel scale.
double median_abs_laplacian(const Views& v, int view) {
    auto lum = [&](int i, int j) {
        const std::size_t g = 3 * v.index(view, i, j);
        return 0.299 * v.rgb[g] + 0.587 * v.rgb[g + 1] + 0.114 * v.rgb[g + 2];
    };
    auto fg = [&](int i, int j) { return v.mask[v.index(view, i, j)] > 0.5f; };
    std::vector<double> values;
    for (int j = 1; j + 1 < v.height; ++j)
        for (int i = 1; i + 1 < v.width; ++i) {
            if (!fg(i, j) || !fg(i - 1, j) || !fg(i + 1, j) || !fg(i, j - 1) || !fg(i, j + 1))
                continue;
            values.push_back(std::fabs(lum(i - 1, j) + lum(i + 1, j) + lum(i, j - 1) +
                                       lum(i, j + 1) - 4.0 * lum(i, j)));
        }
    return Diff::quantile(values, 0.5);
}

// The cropped 8-bit training views of a scene as floats in [0, 1].
Views crops_as_views(const gcray::data::TrainingScene& scene) {
    Views v;
    v.resize(scene.views, scene.image_size, scene.image_size);
    for (std::size_t k = 0; k < v.rgb.size(); ++k)
        v.rgb[k] = scene.rgb[k] / 255.0f;
    for (std::size_t k = 0; k < v.mask.size(); ++k)
        v.mask[k] = scene.mask[k] / 255.0f;
    return v;
}

// The training views (SceneSource at 64 x 64) of textured objects have detail at the pixel scale;
// uniform objects have only shading.
TEST(RenderTexture, TexturedViewsHaveFineScaleContrast) {
    gcray::data::SceneSourceOptions o;
    o.near_samples = 16;
    gcray::data::SceneSource source(gcray::test::context(), o);
    std::vector<double> textured, uniform;
    for (std::uint64_t seed = 0; seed < 40; ++seed) {
        const gcray::data::TrainingScene scene = source.generate(seed, 2);
        for (int view = 0; view < 2; ++view) {
            const double lap = median_abs_laplacian(crops_as_views(scene), view);
            (scene.object.colour_mode == ColourMode::Solid ? textured : uniform).push_back(lap);
        }
    }
    ASSERT_GE(uniform.size(), 4u);
    ASSERT_GE(textured.size(), 40u);
    const auto mean = [](const std::vector<double>& x) {
        double s = 0.0;
        for (double v : x)
            s += v;
        return s / static_cast<double>(x.size());
    };
    const double uniform_mean = mean(uniform);
    const double textured_p10 = Diff::quantile(textured, 0.1);
    std::printf("median |laplacian| of luminance: textured mean %.4f p10 %.4f (%zu views), uniform "
                "mean %.4f (%zu views)\n",
                mean(textured), textured_p10, textured.size(), uniform_mean, uniform.size());
    // Seen: textured 0.105 (p10 0.026), uniform 0.006.
    EXPECT_GT(mean(textured), 5.0 * uniform_mean);
    EXPECT_GT(textured_p10, 3.0 * uniform_mean); // nearly every textured view, not just the mean
}

} // namespace
