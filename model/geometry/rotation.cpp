// Rotation utilities.
#include "model/geometry/rotation.hpp"

#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <cmath>

namespace gcray::geom {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

double rotation_angle(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
    const Eigen::Matrix3d D = A * B.transpose();
    const double cos_part = 0.5 * (D.trace() - 1.0);
    const Eigen::Vector3d sin_axis(D(2, 1) - D(1, 2), D(0, 2) - D(2, 0), D(1, 0) - D(0, 1));
    return std::atan2(0.5 * sin_axis.norm(), cos_part);
}

double rotation_angle_deg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
    return rotation_angle(A, B) * 180.0 / kPi;
}

bool is_rotation(const Eigen::Matrix3d& R, double tol) {
    if (!R.allFinite())
        return false;
    const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    return orth <= tol && R.determinant() > 0.0;
}

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
    std::normal_distribution<double> gauss(0.0, 1.0);
    Eigen::Quaterniond q;
    do {
        q = Eigen::Quaterniond(gauss(rng), gauss(rng), gauss(rng), gauss(rng));
    } while (q.norm() < 1e-6); // probability ~1e-24; keeps the normalisation well defined
    return q.normalized().toRotationMatrix();
}

Eigen::Matrix3d axis_angle(const Eigen::Vector3d& axis, double angle) {
    if (!(axis.norm() > 0.0) || !axis.allFinite() || !std::isfinite(angle))
        throw InvalidArgument("axis_angle: the axis must be finite and non-zero");
    return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

} // namespace gcray::geom
