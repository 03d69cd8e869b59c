// Rotation utilities shared by the geometry code and its tests: the angle between two rotations,
// a rotation check and uniformly random rotations.
#pragma once

#include <Eigen/Core>

#include <random>

namespace gcray::geom {

// Angle in radians of the relative rotation A B^T, accurate near 0 and near pi (atan2 of the
// sine and cosine parts rather than acos of the trace).
double rotation_angle(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B);
double rotation_angle_deg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B);

// True when R is finite, R^T R = I within tol (max abs entry) and det R > 0.
bool is_rotation(const Eigen::Matrix3d& R, double tol = 1e-6);

// A rotation drawn uniformly (Haar measure) from a normalised 4-D Gaussian quaternion.
Eigen::Matrix3d random_rotation(std::mt19937_64& rng);

// The rotation of `angle` radians about `axis` (need not be unit; must be non-zero).
Eigen::Matrix3d axis_angle(const Eigen::Vector3d& axis, double angle);

} // namespace gcray::geom
