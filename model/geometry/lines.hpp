// The least-squares point nearest a set of 3-D lines: used for a camera centre from its rays and
// for the scene centre from the cameras' optical axes (DESIGN.md sections 1 and 4).
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

namespace gcray::geom {

struct NearestPoint {
    Eigen::Vector3d point = Eigen::Vector3d::Zero();
    double rms_distance = 0.0; // root-mean-square distance of the lines from `point`
    double max_distance = 0.0;
    double condition = 0.0; // smallest / largest eigenvalue of the normal matrix, in [0, 1/2]
};

// argmin_c sum_k |(I - d_k d_k^T)(c - p_k)|^2 for lines through p_k with unit directions d_k,
// solved from the 3x3 normal equations. Throws InvalidArgument (message starting with `what`)
// when there are fewer than two lines, the sizes differ, a value is not finite, or the lines are
// (nearly) parallel so the point is not determined (condition below min_condition).
NearestPoint nearest_point_to_lines(const std::vector<Eigen::Vector3d>& points,
                                    const std::vector<Eigen::Vector3d>& unit_directions,
                                    const std::string& what, double min_condition = 1e-10);

} // namespace gcray::geom
