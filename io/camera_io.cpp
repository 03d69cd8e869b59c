// The checks every camera reader and writer applies, with messages that say which entry is wrong.
#include "io/camera_io.hpp"

#include "runtime/error.hpp"

#include <Eigen/Dense>

#include <cmath>
#include <sstream>

namespace gcray::io {

namespace {

std::string number(double v) {
    std::ostringstream s;
    s.imbue(std::locale::classic());
    s.precision(3);
    s << v;
    return s.str();
}

} // namespace

void check_rotation(const Eigen::Matrix3d& R, const std::string& where, double tol) {
    if (!R.allFinite())
        throw InvalidArgument(where + ": R has a non-finite entry (NaN or inf)");
    const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (orth > tol)
        throw InvalidArgument(where + ": R is not a rotation (max |R^T R - I| = " + number(orth) +
                              ", tolerance " + number(tol) + ")");
    const double det = R.determinant();
    if (std::abs(det - 1.0) > tol)
        throw InvalidArgument(where + ": R is not a rotation (det R = " + number(det) +
                              ", a reflection or scaled)");
}

void check_camera(const geom::Camera& camera, const std::string& where) {
    check_rotation(camera.R, where, kRotationTolerance);
    if (!camera.t.allFinite())
        throw InvalidArgument(where + ": t has a non-finite entry (NaN or inf)");
    const Eigen::Matrix3d& K = camera.K;
    if (!K.allFinite())
        throw InvalidArgument(where + ": K has a non-finite entry (NaN or inf)");
    if (K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0)
        throw InvalidArgument(where +
                              ": K is not a pinhole matrix (needs K10 = K20 = K21 = 0, K22 = 1)");
    if (!(K(0, 0) > 0.0) || !(K(1, 1) > 0.0))
        throw InvalidArgument(where + ": focal length is not positive (fx = " + number(K(0, 0)) +
                              ", fy = " + number(K(1, 1)) + ")");
    if (camera.width <= 0 || camera.height <= 0)
        throw InvalidArgument(where + ": image size " + std::to_string(camera.width) + "x" +
                              std::to_string(camera.height) + " is not positive");
}

Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M) {
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    return svd.matrixU() * D * svd.matrixV().transpose();
}

} // namespace gcray::io
