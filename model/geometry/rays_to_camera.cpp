// Rays to a camera: least-squares centre, RANSAC homography + QR split, or Procrustes.
#include "model/geometry/rays_to_camera.hpp"

#include "model/geometry/lines.hpp"
#include "runtime/error.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace gcray::geom {

namespace {

constexpr double kPi = 3.14159265358979323846;

double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / kPi;
}

// A rotation whose third row is the unit vector w, so Q w = (0, 0, 1).
Eigen::Matrix3d frame_with_z(const Eigen::Vector3d& w) {
    Eigen::Index least;
    w.cwiseAbs().minCoeff(&least);
    Eigen::Vector3d helper = Eigen::Vector3d::Zero();
    helper(least) = 1.0;
    const Eigen::Vector3d x = (helper - helper.dot(w) * w).normalized();
    Eigen::Matrix3d Q;
    Q.row(0) = x.transpose();
    Q.row(1) = w.cross(x).transpose();
    Q.row(2) = w.transpose();
    return Q;
}

void validate_rays(const RayBundle& rays) {
    rays.check_shape("rays_to_camera");
    if (rays.size() < 4)
        throw InvalidArgument("rays_to_camera: need at least 4 rays for a camera, got " +
                              std::to_string(rays.size()));
    for (int k = 0; k < rays.size(); ++k) {
        if (!rays.v[k].allFinite() || !rays.m[k].allFinite())
            throw InvalidArgument("rays_to_camera: ray " + std::to_string(k) +
                                  " has a non-finite direction or moment");
        if (!(rays.v[k].norm() > 1e-12))
            throw InvalidArgument("rays_to_camera: ray " + std::to_string(k) +
                                  " has a zero-length direction");
    }
}

// Dehomogenised image of x under H with H(2, 2) fixed to 1: residual and Jacobian with respect
// to the other eight entries (row-major).
struct Projection {
    Eigen::Vector2d value;
    Eigen::Matrix<double, 2, 8> jacobian;
};

Projection project(const Eigen::Matrix3d& H, const Eigen::Vector2d& src) {
    const Eigen::Vector3d x(src.x(), src.y(), 1.0);
    const double a = H.row(0).dot(x), b = H.row(1).dot(x), w = H.row(2).dot(x);
    Projection p;
    p.value = Eigen::Vector2d(a / w, b / w);
    p.jacobian.setZero();
    p.jacobian.block<1, 3>(0, 0) = x.transpose() / w;
    p.jacobian.block<1, 3>(1, 3) = x.transpose() / w;
    p.jacobian.block<1, 2>(0, 6) = -a / (w * w) * src.transpose();
    p.jacobian.block<1, 2>(1, 6) = -b / (w * w) * src.transpose();
    return p;
}

double reprojection_cost(const Eigen::Matrix3d& H, const std::vector<Eigen::Vector2d>& src,
                         const std::vector<Eigen::Vector2d>& dst) {
    double cost = 0.0;
    for (std::size_t i = 0; i < src.size(); ++i)
        cost += (project(H, src[i]).value - dst[i]).squaredNorm();
    return cost;
}

// Levenberg-Marquardt on the destination reprojection error (the noise is in the directions,
// the pixel grid is exact, so this is the maximum-likelihood fit for isotropic noise).
Eigen::Matrix3d refine_homography(Eigen::Matrix3d H, const std::vector<Eigen::Vector2d>& src,
                                  const std::vector<Eigen::Vector2d>& dst, int iterations) {
    if (!(std::abs(H(2, 2)) > 1e-8))
        return H; // the H(2, 2) = 1 gauge does not fit this H; keep OpenCV's fit
    H /= H(2, 2);
    double cost = reprojection_cost(H, src, dst);
    double lambda = 1e-3;
    for (int it = 0; it < iterations && cost > 0.0; ++it) {
        Eigen::Matrix<double, 8, 8> JtJ = Eigen::Matrix<double, 8, 8>::Zero();
        Eigen::Matrix<double, 8, 1> Jtr = Eigen::Matrix<double, 8, 1>::Zero();
        for (std::size_t i = 0; i < src.size(); ++i) {
            const Projection p = project(H, src[i]);
            JtJ += p.jacobian.transpose() * p.jacobian;
            Jtr += p.jacobian.transpose() * (p.value - dst[i]);
        }
        bool improved = false;
        for (int tries = 0; tries < 10 && !improved; ++tries) {
            Eigen::Matrix<double, 8, 8> A = JtJ;
            A.diagonal() *= 1.0 + lambda;
            const Eigen::Matrix<double, 8, 1> step = A.ldlt().solve(-Jtr);
            Eigen::Matrix3d candidate = H;
            for (int j = 0; j < 8; ++j)
                candidate(j / 3, j % 3) += step(j);
            const double candidate_cost = reprojection_cost(candidate, src, dst);
            if (std::isfinite(candidate_cost) && candidate_cost < cost) {
                const double gain = cost - candidate_cost;
                H = candidate;
                cost = candidate_cost;
                lambda = std::max(lambda * 0.1, 1e-12);
                improved = true;
                if (gain <= 1e-15 * cost)
                    return H;
            } else {
                lambda *= 10.0;
            }
        }
        if (!improved)
            break;
    }
    return H;
}

struct HomographyFit {
    Eigen::Matrix3d R, K;
    std::vector<int> inliers;
};

// H maps normalised patch-centre pixels of an identity camera to the rays' directions expressed
// in a frame Q0 whose z axis is their mean direction (so no direction is near the plane z = 0
// where dehomogenising blows up, whatever way the camera looks in the world). With pixel
// coordinates x, v ~ R^T K^-1 x, so H T ~ Q0 R^T K^-1 = (orthogonal)(upper triangular): a QR.
HomographyFit fit_homography(const RayBundle& rays, const RaysToCameraOptions& options) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& v : rays.v)
        mean += v;
    if (!(mean.norm() > 1e-6 * rays.size()))
        throw InvalidArgument("rays_to_camera: the ray directions spread over the whole sphere, "
                              "so they cannot come from one pinhole camera");
    const Eigen::Matrix3d Q0 = frame_with_z(mean.normalized());

    const double s = 0.5 * std::max(rays.width, rays.height);
    const double cx = 0.5 * rays.width, cy = 0.5 * rays.height;
    std::vector<int> index;
    std::vector<cv::Point2d> src_cv, dst_cv;
    std::vector<Eigen::Vector2d> src, dst;
    for (int k = 0; k < rays.size(); ++k) {
        const Eigen::Vector3d v = Q0 * rays.v[k];
        if (v.z() <= 1e-3)
            continue; // more than ~90 degrees from the mean: no image point on this chart
        const Eigen::Vector2d px = rays.pixel(k);
        src.emplace_back((px.x() - cx) / s, (px.y() - cy) / s);
        dst.emplace_back(v.x() / v.z(), v.y() / v.z());
        src_cv.emplace_back(src.back().x(), src.back().y());
        dst_cv.emplace_back(dst.back().x(), dst.back().y());
        index.push_back(k);
    }
    if (index.size() < 4)
        throw InvalidArgument("rays_to_camera: fewer than 4 rays lie within 90 degrees of the "
                              "mean direction; the rays do not form a pinhole camera");
    std::vector<unsigned char> inlier_mask;
    const cv::Mat H_cv =
        cv::findHomography(src_cv, dst_cv, cv::RANSAC, options.ransac_threshold, inlier_mask,
                           options.ransac_max_iters, options.ransac_confidence);
    if (H_cv.empty() || H_cv.rows != 3 || H_cv.cols != 3)
        throw InvalidArgument("rays_to_camera: no homography maps the pixel grid onto the ray "
                              "directions (degenerate directions)");
    Eigen::Matrix3d H;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            H(r, c) = H_cv.at<double>(r, c);

    // RANSAC keeps the minimal-sample model with the most rays within a fixed threshold. Refit
    // on those in double precision, then re-classify with the refined H and a threshold of 3x
    // the inliers' median residual (for Gaussian direction noise the 2-D residual's median is
    // ~1.18 sigma, so this keeps ~99.8% of the good rays), within [1, 5] x the RANSAC threshold,
    // until the set settles: a fixed threshold alone drops many good rays once the noise nears it.
    std::vector<char> is_inlier(index.size(), 0);
    for (std::size_t i = 0; i < index.size() && i < inlier_mask.size(); ++i)
        is_inlier[i] = inlier_mask[i] ? 1 : 0;
    std::vector<Eigen::Vector2d> src_in, dst_in;
    const auto refit = [&]() {
        src_in.clear();
        dst_in.clear();
        for (std::size_t i = 0; i < index.size(); ++i)
            if (is_inlier[i]) {
                src_in.push_back(src[i]);
                dst_in.push_back(dst[i]);
            }
        if (src_in.size() < 4)
            throw InvalidArgument("rays_to_camera: only " + std::to_string(src_in.size()) +
                                  " rays agree with the best homography; need at least 4");
        H = refine_homography(H, src_in, dst_in, options.refine_iterations);
        if (!H.allFinite())
            throw InvalidArgument("rays_to_camera: the homography is not finite");
    };
    refit();
    for (int round = 0; round < 6; ++round) {
        std::vector<double> residual(index.size()), inlier_residual;
        for (std::size_t i = 0; i < index.size(); ++i) {
            const double r = (project(H, src[i]).value - dst[i]).norm();
            residual[i] = std::isfinite(r) ? r : std::numeric_limits<double>::infinity();
            if (is_inlier[i])
                inlier_residual.push_back(residual[i]);
        }
        const auto mid = inlier_residual.begin() + inlier_residual.size() / 2;
        std::nth_element(inlier_residual.begin(), mid, inlier_residual.end());
        const double threshold =
            std::clamp(3.0 * *mid, options.ransac_threshold, 5.0 * options.ransac_threshold);
        bool changed = false;
        for (std::size_t i = 0; i < index.size(); ++i) {
            const char now = residual[i] < threshold ? 1 : 0;
            changed = changed || now != is_inlier[i];
            is_inlier[i] = now;
        }
        if (!changed)
            break;
        refit();
    }
    HomographyFit fit;
    for (std::size_t i = 0; i < index.size(); ++i)
        if (is_inlier[i])
            fit.inliers.push_back(index[i]);

    // Dehomogenising hid the sign of H: directions point forwards (positive depth).
    int forward = 0;
    for (const Eigen::Vector2d& x : src_in)
        forward += H.row(2).dot(Eigen::Vector3d(x.x(), x.y(), 1.0)) > 0.0 ? 1 : -1;
    if (forward < 0)
        H = -H;

    Eigen::Matrix3d T;
    T << 1.0 / s, 0.0, -cx / s, 0.0, 1.0 / s, -cy / s, 0.0, 0.0, 1.0;
    const Eigen::Matrix3d H_pixels = H * T;
    if (!(H_pixels.determinant() > 0.0))
        throw InvalidArgument("rays_to_camera: the rays are mirror-imaged (the homography has a "
                              "negative determinant), so no rotation maps the pixel grid onto "
                              "them");
    const Eigen::HouseholderQR<Eigen::Matrix3d> qr(H_pixels);
    Eigen::Matrix3d Q = qr.householderQ();
    Eigen::Matrix3d U = qr.matrixQR().triangularView<Eigen::Upper>();
    for (int i = 0; i < 3; ++i)
        if (U(i, i) < 0.0) { // H = (Q D)(D U) with D = diag(+-1) makes U's diagonal positive
            Q.col(i) = -Q.col(i);
            U.row(i) = -U.row(i);
        }
    // det Q = sign(det H) = +1 here, so Q is a rotation and so is R.
    fit.R = Q.transpose() * Q0;
    fit.K = U.inverse();
    fit.K /= fit.K(2, 2);
    return fit;
}

// The rotation taking the rays `which` onto the camera-frame directions K^-1 [u, v, 1].
Eigen::Matrix3d procrustes(const RayBundle& rays, const Eigen::Matrix3d& K,
                           const std::vector<int>& which) {
    const Eigen::Matrix3d K_inv = K.inverse();
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero(); // sum of camera-frame a_k times world b_k^T
    for (int k : which) {
        const Eigen::Vector2d px = rays.pixel(k);
        const Eigen::Vector3d a = (K_inv * Eigen::Vector3d(px.x(), px.y(), 1.0)).normalized();
        M += a * rays.v[k].transpose();
    }
    // argmax_R tr(R M^T) over rotations (Kabsch): R = U diag(1, 1, det(U V^T)) V^T.
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
    return svd.matrixU() * D * svd.matrixV().transpose();
}

// Square pixels, no skew, focal f, principal point pp.
Eigen::Matrix3d focal_K(double f, const Eigen::Vector2d& pp) {
    Eigen::Matrix3d K;
    K << f, 0.0, pp.x(), 0.0, f, pp.y(), 0.0, 0.0, 1.0;
    return K;
}

// Procrustes residual sum_k |R b_k - a_k|^2 = 2 n - 2 tr(R M^T) at the best R for K(f).
double focal_residual(const RayBundle& rays, const std::vector<int>& which, double f,
                      const Eigen::Vector2d& pp) {
    const Eigen::Matrix3d K = focal_K(f, pp);
    const Eigen::Matrix3d R = procrustes(rays, K, which);
    double sum = 0.0;
    for (int k : which) {
        const Eigen::Vector2d px = rays.pixel(k);
        const Eigen::Vector3d a =
            Eigen::Vector3d((px.x() - K(0, 2)) / f, (px.y() - K(1, 2)) / f, 1.0).normalized();
        sum += (R * rays.v[k] - a).squaredNorm();
    }
    return sum;
}

// Golden-section search over log f in [f0 / 2, 2 f0], widened while the minimum sits on an end;
// the residual is smooth and unimodal near the answer, and ~60 steps shrink the bracket to 1e-13.
double best_focal(const RayBundle& rays, const std::vector<int>& which, double f0,
                  const Eigen::Vector2d& pp) {
    double lo = std::log(f0) - std::log(2.0), hi = std::log(f0) + std::log(2.0);
    for (int widen = 0; widen < 8; ++widen) {
        const double at_lo = focal_residual(rays, which, std::exp(lo), pp);
        const double at_hi = focal_residual(rays, which, std::exp(hi), pp);
        const double mid = focal_residual(rays, which, f0, pp);
        if (at_lo > mid && at_hi > mid)
            break;
        if (at_lo <= mid)
            lo -= std::log(2.0);
        if (at_hi <= mid)
            hi += std::log(2.0);
    }
    const double g = 0.5 * (std::sqrt(5.0) - 1.0);
    double a = hi - g * (hi - lo), b = lo + g * (hi - lo);
    double fa = focal_residual(rays, which, std::exp(a), pp),
           fb = focal_residual(rays, which, std::exp(b), pp);
    for (int it = 0; it < 80 && hi - lo > 1e-13; ++it) {
        if (fa < fb) {
            hi = b;
            b = a;
            fb = fa;
            a = hi - g * (hi - lo);
            fa = focal_residual(rays, which, std::exp(a), pp);
        } else {
            lo = a;
            a = b;
            fa = fb;
            b = lo + g * (hi - lo);
            fb = focal_residual(rays, which, std::exp(b), pp);
        }
    }
    return std::exp(0.5 * (lo + hi));
}

NearestPoint centre_of(const RayBundle& rays, const std::vector<int>& which) {
    std::vector<Eigen::Vector3d> points, dirs;
    for (int k : which) {
        points.push_back(rays.closest_point(k));
        dirs.push_back(rays.v[k]);
    }
    return nearest_point_to_lines(points, dirs, "rays_to_camera");
}

} // namespace

RaysToCameraResult rays_to_camera(const RayBundle& input, const RaysToCameraOptions& options) {
    validate_rays(input);
    if (options.principal_point) {
        if (!options.principal_point->allFinite())
            throw InvalidArgument("rays_to_camera: the principal point is not finite");
        if (options.known_K || options.intrinsics != IntrinsicsModel::FocalOnly)
            throw InvalidArgument("rays_to_camera: a principal point is only used by FocalOnly "
                                  "without a known K");
    }
    RayBundle rays = input;
    canonicalize(rays);

    std::vector<int> all(rays.size());
    for (int k = 0; k < rays.size(); ++k)
        all[k] = k;
    // First from every ray: this is where parallel rays are reported, before any fitting.
    NearestPoint centre = centre_of(rays, all);

    RaysToCameraResult out;
    out.report.rays = rays.size();
    Camera& cam = out.camera;
    cam.width = rays.width;
    cam.height = rays.height;
    if (options.known_K) {
        const Eigen::Matrix3d& K = *options.known_K;
        const double scale = K.cwiseAbs().maxCoeff();
        if (!K.allFinite() || !(std::abs(K.determinant()) > 1e-12 * scale * scale * scale))
            throw InvalidArgument("rays_to_camera: the known K is not finite or is singular");
        cam.K = K;
        cam.R = procrustes(rays, K, all);
        out.report.inliers = rays.size();
    } else {
        const HomographyFit fit = fit_homography(rays, options);
        cam.K = fit.K;
        cam.R = fit.R;
        if (options.intrinsics == IntrinsicsModel::FocalOnly) {
            const Eigen::Vector2d pp = options.principal_point.value_or(
                Eigen::Vector2d(0.5 * rays.width, 0.5 * rays.height));
            cam.K = focal_K(best_focal(rays, fit.inliers, std::sqrt(fit.K(0, 0) * fit.K(1, 1)), pp),
                            pp);
            cam.R = procrustes(rays, cam.K, fit.inliers);
        }
        out.report.homography = true;
        out.report.inliers = static_cast<int>(fit.inliers.size());
        if (fit.inliers.size() < all.size()) // outlier directions likely have bad moments too
            centre = centre_of(rays, fit.inliers);
    }
    cam.t = -cam.R * centre.point;
    out.report.centre_rms = centre.rms_distance;
    out.report.centre_max = centre.max_distance;
    out.report.centre_condition = centre.condition;

    double sum_sq = 0.0;
    for (int k = 0; k < rays.size(); ++k) {
        const Eigen::Vector2d px = rays.pixel(k);
        const double err = angle_deg(cam.direction(px.x(), px.y()), rays.v[k]);
        sum_sq += err * err;
        out.report.direction_max_deg = std::max(out.report.direction_max_deg, err);
    }
    out.report.direction_rms_deg = std::sqrt(sum_sq / rays.size());
    return out;
}

} // namespace gcray::geom
