// Least-squares nearest point to lines through the 3x3 normal equations.
#include "model/geometry/lines.hpp"

#include "runtime/error.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace gcray::geom {

NearestPoint nearest_point_to_lines(const std::vector<Eigen::Vector3d>& points,
                                    const std::vector<Eigen::Vector3d>& unit_directions,
                                    const std::string& what, double min_condition) {
    if (points.size() != unit_directions.size())
        throw InvalidArgument(what + ": " + std::to_string(points.size()) + " points but " +
                              std::to_string(unit_directions.size()) + " directions");
    if (points.size() < 2)
        throw InvalidArgument(what + ": need at least 2 lines, got " +
                              std::to_string(points.size()));
    // (I - d d^T) is a symmetric projector, so the normal equations are sum P_k c = sum P_k p_k.
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (std::size_t k = 0; k < points.size(); ++k) {
        if (!points[k].allFinite() || !unit_directions[k].allFinite())
            throw InvalidArgument(what + ": line " + std::to_string(k) + " is not finite");
        const Eigen::Matrix3d P =
            Eigen::Matrix3d::Identity() - unit_directions[k] * unit_directions[k].transpose();
        A += P;
        b += P * points[k];
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A);
    const Eigen::Vector3d lambda = eig.eigenvalues(); // ascending
    NearestPoint out;
    out.condition = lambda(2) > 0.0 ? lambda(0) / lambda(2) : 0.0;
    if (!(out.condition >= min_condition))
        throw InvalidArgument(what + ": the lines are (nearly) parallel, so no point is nearest " +
                              "to all of them (condition " + std::to_string(out.condition) + ")");
    // Solve in the eigenbasis: A is well conditioned here, and this reuses the decomposition.
    out.point = eig.eigenvectors() *
                ((eig.eigenvectors().transpose() * b).array() / lambda.array()).matrix();
    double sum_sq = 0.0;
    for (std::size_t k = 0; k < points.size(); ++k) {
        const Eigen::Vector3d off = out.point - points[k];
        const double dist = (off - off.dot(unit_directions[k]) * unit_directions[k]).norm();
        sum_sq += dist * dist;
        out.max_distance = std::max(out.max_distance, dist);
    }
    out.rms_distance = std::sqrt(sum_sq / static_cast<double>(points.size()));
    return out;
}

} // namespace gcray::geom
