// vtkFlyingEdges3D over an SDF grid wrapped as vtkImageData, with the checks and the face
// orientation that gcray's meshes promise.
#include "io/marching_cubes.hpp"

#include "runtime/error.hpp"

#include <vtkCellArray.h>
#include <vtkDoubleArray.h>
#include <vtkFloatArray.h>
#include <vtkFlyingEdges3D.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

namespace gcray::io {

namespace {

template <typename T>
geom::TriangleMesh extract(const T* values, std::size_t count, int G, double bound, double iso) {
    if (G < 2)
        throw InvalidArgument("marching_cubes: resolution must be >= 2, got " + std::to_string(G));
    const auto g = static_cast<std::size_t>(G);
    if (g > 1u << 20 || count / g / g != g || count % (g * g) != 0)
        throw InvalidArgument("marching_cubes: " + std::to_string(count) +
                              " values for a grid of resolution " + std::to_string(G) +
                              " (needs G^3)");
    if (values == nullptr)
        throw InvalidArgument("marching_cubes: null values");
    if (!(bound > 0.0) || !std::isfinite(bound))
        throw InvalidArgument("marching_cubes: bound must be finite and > 0, got " +
                              std::to_string(bound));
    if (!std::isfinite(iso))
        throw InvalidArgument("marching_cubes: iso must be finite");
    const double h = 2.0 * bound / (G - 1);
    // Values within eps of the level move out to level +- eps (keeping their side), so every
    // vertex sits at least about eps from the grid points of its edge. Otherwise the vertices of
    // several edges meeting at a grid point on (or within rounding of) the level coincide, and
    // their triangles collapse, or merge when the mesh is stored as float and read back.
    const T level = static_cast<T>(iso);
    const T eps = std::max(static_cast<T>(1e-4 * h), std::numeric_limits<T>::min());
    const T up = std::max(static_cast<T>(level + eps),
                          std::nextafter(level, std::numeric_limits<T>::infinity()));
    const T down = std::min(static_cast<T>(level - eps),
                            std::nextafter(level, -std::numeric_limits<T>::infinity()));
    std::size_t near_level = 0;
    for (std::size_t i = 0; i < count; ++i) {
        if (!std::isfinite(values[i])) {
            const std::size_t x = i % g, y = i / g % g, z = i / g / g;
            throw InvalidArgument("marching_cubes: value " + std::to_string(i) + " (x " +
                                  std::to_string(x) + ", y " + std::to_string(y) + ", z " +
                                  std::to_string(z) + ") is not finite");
        }
        near_level += values[i] > down && values[i] < up;
    }

    using Array = std::conditional_t<std::is_same_v<T, float>, vtkFloatArray, vtkDoubleArray>;
    vtkNew<Array> scalars;
    if (near_level == 0) {
        // VTK only reads the grid; save = 1 keeps it from freeing memory it does not own.
        scalars->SetArray(const_cast<T*>(values), static_cast<vtkIdType>(count), 1);
    } else {
        scalars->SetNumberOfValues(static_cast<vtkIdType>(count));
        for (std::size_t i = 0; i < count; ++i) {
            const T v = values[i];
            scalars->SetValue(static_cast<vtkIdType>(i),
                              v >= up || v <= down ? v : (v >= level ? up : down));
        }
    }
    vtkNew<vtkImageData> image;
    image->SetDimensions(G, G, G);
    image->SetOrigin(-bound, -bound, -bound);
    image->SetSpacing(h, h, h);
    image->GetPointData()->SetScalars(scalars);

    vtkNew<vtkFlyingEdges3D> contour;
    contour->SetInputData(image);
    contour->SetNumberOfContours(1);
    contour->SetValue(0, iso);
    contour->ComputeNormalsOff();
    contour->ComputeGradientsOff();
    contour->ComputeScalarsOff();
    contour->InterpolateAttributesOff();
    contour->Update();

    vtkPolyData* out = contour->GetOutput();
    geom::TriangleMesh mesh;
    vtkPoints* points = out->GetPoints();
    const vtkIdType n_points = points ? points->GetNumberOfPoints() : 0;
    mesh.vertices.resize(static_cast<std::size_t>(n_points));
    for (vtkIdType i = 0; i < n_points; ++i)
        points->GetPoint(i, mesh.vertices[static_cast<std::size_t>(i)].data());
    vtkCellArray* polys = out->GetPolys();
    if (polys == nullptr)
        return mesh;
    mesh.faces.reserve(static_cast<std::size_t>(polys->GetNumberOfCells()));
    vtkIdType npts = 0;
    const vtkIdType* ids = nullptr;
    polys->InitTraversal();
    // vtkFlyingEdges3D winds its triangles clockwise seen from the side of larger values;
    // swapping two corners turns them outwards.
    while (polys->GetNextCell(npts, ids))
        if (npts == 3)
            mesh.faces.emplace_back(static_cast<int>(ids[0]), static_cast<int>(ids[2]),
                                    static_cast<int>(ids[1]));
    return mesh;
}

} // namespace

geom::TriangleMesh marching_cubes(const float* values, std::size_t count, int resolution,
                                  double bound, double iso) {
    return extract(values, count, resolution, bound, iso);
}

geom::TriangleMesh marching_cubes(const std::vector<float>& values, int resolution, double bound,
                                  double iso) {
    return extract(values.data(), values.size(), resolution, bound, iso);
}

geom::TriangleMesh marching_cubes(const std::vector<double>& values, int resolution, double bound,
                                  double iso) {
    return extract(values.data(), values.size(), resolution, bound, iso);
}

} // namespace gcray::io
