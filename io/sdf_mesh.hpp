// Meshes of signed distance fields for inference and evaluation (DESIGN.md sections 8 and 9):
// the network's SDF of one scene, a procedural object's ground truth, and the surface scores of a
// predicted SDF grid. They live in io/ rather than model/infer/ because marching cubes is VTK's
// (io/marching_cubes.hpp) and io/ depends on model/, not the other way round.
#pragma once

#include "model/geometry/mesh.hpp"
#include "model/geometry/normalize.hpp"
#include "model/infer/sdf_grid_evaluator.hpp"
#include "model/infer/surface_scores.hpp"
#include "model/metrics/surface_metrics.hpp"
#include "model/scenes/procedural.hpp"

#include <vector>

namespace gcray::io {

// The zero level set of scene_b's SDF on the evaluator's lattice (normalised frame), for the
// planes of the network's last encode at batch size s. Empty when the SDF does not cross zero
// inside the lattice's cube. The field is evaluated near its surface only
// (SdfGridEvaluator::evaluate_near_surface): the dense lattice's mesh where |grad F| <= 2.
geom::TriangleMesh sdf_mesh(Context& ctx, infer::SdfGridEvaluator& grid, net::GCRayNet& net,
                            const net::BatchSize& s, int scene_b);

// The ground-truth mesh of a procedural object in its world frame: marching cubes of the
// analytic CSG distance on a resolution^3 lattice over [-bound, bound]^3 (the object lies in
// the unit sphere, so the default bound leaves the lattice a margin). CSG edges are rounded off
// by about a cell, so the resolution bounds how well F-scores at small thresholds can come out.
geom::TriangleMesh procedural_mesh(const scenes::ProceduralObject& object, int resolution = 128,
                                   double bound = 1.05);

// A predicted SDF grid (values in io::marching_cubes' layout over [-bound, bound]^3 of a subset's
// normalised frame) against a GT mesh in the world frame (e.g. procedural_mesh): marching cubes,
// then infer::score_surface (an empty surface scores as infer::empty_surface_scores).
metrics::SurfaceScores score_sdf_grid(const std::vector<float>& values, int resolution,
                                      double bound, const geom::TriangleMesh& ground_truth,
                                      const geom::SimilarityTransform& world_to_normalized,
                                      const infer::SurfaceScoreOptions& options = {});

} // namespace gcray::io
