// Mesh files: VTK readers and writers, the conversion to TriangleMesh, and the checks that turn
// a bad file into an error naming it.
#include "io/mesh_io.hpp"

#include "io/mesh_formats.hpp"
#include "model/geometry/bvh.hpp"
#include "runtime/error.hpp"

#include <vtkCallbackCommand.h>
#include <vtkCellArray.h>
#include <vtkCommand.h>
#include <vtkExecutive.h>
#include <vtkNew.h>
#include <vtkOBJReader.h>
#include <vtkOBJWriter.h>
#include <vtkPLYReader.h>
#include <vtkPLYWriter.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSTLReader.h>
#include <vtkSmartPointer.h>
#include <vtkTriangleFilter.h>

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <system_error>
#include <unordered_map>
#include <vector>

namespace gcray::io {

namespace fs = std::filesystem;
using geom::TriangleMesh;

namespace {

[[noreturn]] void fail(const fs::path& path, const std::string& what) {
    throw InvalidArgument("mesh file '" + path.string() + "': " + what);
}

std::string lower_extension(const fs::path& path) {
    std::string ext = path.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return ext;
}

// Collects the error and warning messages a VTK algorithm emits, which VTK would otherwise
// print to the terminal, so they can go into our exception instead.
class VtkMessages {
  public:
    explicit VtkMessages(vtkObject* object) {
        callback_->SetCallback(&VtkMessages::on_message);
        callback_->SetClientData(this);
        object->AddObserver(vtkCommand::ErrorEvent, callback_);
        object->AddObserver(vtkCommand::WarningEvent, callback_);
    }
    bool has_errors() const { return !errors_.empty(); }
    // The errors, else the warnings, on one line.
    std::string text() const { return errors_.empty() ? warnings_ : errors_; }

  private:
    static void on_message(vtkObject*, unsigned long event, void* self, void* message) {
        auto* m = static_cast<VtkMessages*>(self);
        std::string& into = event == vtkCommand::ErrorEvent ? m->errors_ : m->warnings_;
        std::string text = message ? static_cast<const char*>(message) : "(no message)";
        // Drop VTK's "ERROR: In <source>, line <n> <class> (<address>): " prefix.
        const std::size_t prefix = text.find("): ");
        if (text.rfind("ERROR: In ", 0) == 0 || text.rfind("Warning: In ", 0) == 0)
            if (prefix != std::string::npos)
                text.erase(0, prefix + 3);
        // One line, printable, short: messages may quote bytes of a binary file.
        for (char& c : text)
            if (!std::isprint(static_cast<unsigned char>(c)))
                c = c == '\n' || c == '\t' ? ' ' : '?';
        if (text.size() > 200)
            text = text.substr(0, 200) + "...";
        while (!text.empty() && text.back() == ' ')
            text.pop_back();
        into += (into.empty() ? "" : "; ") + text;
    }
    vtkNew<vtkCallbackCommand> callback_;
    std::string errors_, warnings_;
};

template <typename Reader>
vtkSmartPointer<vtkPolyData> read_with_vtk(const fs::path& path, const char* format) {
    vtkNew<Reader> reader;
    VtkMessages messages(reader);
    // The pipeline reports a failed reader again, through the executive.
    VtkMessages pipeline(reader->GetExecutive());
    reader->SetFileName(path.c_str());
    reader->Update();
    if (messages.has_errors() || pipeline.has_errors() || reader->GetErrorCode() != 0)
        fail(path, std::string("VTK cannot read it as ") + format +
                       (messages.text().empty() ? "" : ": " + messages.text()));
    vtkSmartPointer<vtkPolyData> out = reader->GetOutput();
    return out;
}

// OFF through our parser, into the same polydata path as the VTK formats.
vtkSmartPointer<vtkPolyData> read_off(const fs::path& path) {
    const detail::PolygonMesh parsed = detail::read_off(path);
    vtkNew<vtkPoints> points;
    points->SetDataTypeToDouble();
    points->SetNumberOfPoints(static_cast<vtkIdType>(parsed.vertices.size()));
    for (std::size_t i = 0; i < parsed.vertices.size(); ++i)
        points->SetPoint(static_cast<vtkIdType>(i), parsed.vertices[i].data());
    vtkNew<vtkCellArray> polys;
    std::vector<vtkIdType> ids;
    for (std::size_t k = 0; k + 1 < parsed.offsets.size(); ++k) {
        ids.assign(parsed.indices.begin() + static_cast<long>(parsed.offsets[k]),
                   parsed.indices.begin() + static_cast<long>(parsed.offsets[k + 1]));
        polys->InsertNextCell(static_cast<vtkIdType>(ids.size()), ids.data());
    }
    vtkSmartPointer<vtkPolyData> out = vtkSmartPointer<vtkPolyData>::New();
    out->SetPoints(points);
    out->SetPolys(polys);
    return out;
}

// --- VTK polydata -> TriangleMesh ------------------------------------------------------------

TriangleMesh to_mesh(vtkPolyData* data, const fs::path& path) {
    vtkPoints* points = data->GetPoints();
    const vtkIdType n_points = points ? points->GetNumberOfPoints() : 0;
    if (n_points > std::numeric_limits<int>::max())
        fail(path, "more than 2^31 vertices");
    TriangleMesh mesh;
    mesh.vertices.resize(static_cast<std::size_t>(n_points));
    for (vtkIdType i = 0; i < n_points; ++i) {
        points->GetPoint(i, mesh.vertices[static_cast<std::size_t>(i)].data());
        if (!mesh.vertices[static_cast<std::size_t>(i)].allFinite())
            fail(path, "vertex " + std::to_string(i) + " is not finite (NaN or infinite)");
    }
    // Readers do not check indices; nothing may look at a cell before this does.
    vtkIdType face = 0;
    bool all_triangles = data->GetNumberOfStrips() == 0;
    for (vtkCellArray* cells : {data->GetPolys(), data->GetStrips()}) {
        if (cells == nullptr)
            continue;
        vtkIdType npts = 0;
        const vtkIdType* ids = nullptr;
        cells->InitTraversal();
        while (cells->GetNextCell(npts, ids)) {
            for (vtkIdType k = 0; k < npts; ++k)
                if (ids[k] < 0 || ids[k] >= n_points)
                    fail(path, "face " + std::to_string(face) + " refers to vertex " +
                                   std::to_string(ids[k]) + " but there are " +
                                   std::to_string(n_points) + " vertices");
            all_triangles = all_triangles && npts == 3;
            ++face;
        }
    }
    if (face == 0)
        fail(path, "the file has no triangles or polygons");

    vtkSmartPointer<vtkPolyData> triangles = data;
    if (!all_triangles) {
        vtkNew<vtkTriangleFilter> filter;
        VtkMessages filter_messages(filter);
        filter->SetInputData(data);
        filter->PassVertsOff();
        filter->PassLinesOff();
        filter->Update();
        if (filter_messages.has_errors())
            fail(path, "cannot triangulate its polygons: " + filter_messages.text());
        triangles = filter->GetOutput();
    }
    vtkCellArray* polys = triangles->GetPolys();
    mesh.faces.reserve(static_cast<std::size_t>(polys->GetNumberOfCells()));
    vtkIdType npts = 0;
    const vtkIdType* ids = nullptr;
    polys->InitTraversal();
    while (polys->GetNextCell(npts, ids))
        if (npts == 3)
            mesh.faces.emplace_back(static_cast<int>(ids[0]), static_cast<int>(ids[1]),
                                    static_cast<int>(ids[2]));
    weld_identical_vertices(mesh);
    if (mesh.faces.empty())
        fail(path, "no triangles with three distinct vertices");
    return mesh;
}

vtkSmartPointer<vtkPolyData> to_polydata(const TriangleMesh& mesh) {
    vtkNew<vtkPoints> points;
    points->SetDataTypeToDouble();
    points->SetNumberOfPoints(static_cast<vtkIdType>(mesh.vertices.size()));
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
        points->SetPoint(static_cast<vtkIdType>(i), mesh.vertices[i].data());
    vtkNew<vtkCellArray> polys;
    polys->AllocateExact(static_cast<vtkIdType>(mesh.faces.size()),
                         3 * static_cast<vtkIdType>(mesh.faces.size()));
    for (const Eigen::Vector3i& f : mesh.faces) {
        const vtkIdType ids[3] = {f[0], f[1], f[2]};
        polys->InsertNextCell(3, ids);
    }
    vtkSmartPointer<vtkPolyData> data = vtkSmartPointer<vtkPolyData>::New();
    data->SetPoints(points);
    data->SetPolys(polys);
    return data;
}

template <typename Writer>
void write_with_vtk(Writer* writer, vtkPolyData* data, const fs::path& tmp, const fs::path& path) {
    VtkMessages messages(writer);
    writer->SetInputData(data);
    writer->SetFileName(tmp.c_str());
    const int ok = writer->Write();
    if (ok != 1 || messages.has_errors() || writer->GetErrorCode() != 0) {
        std::error_code ignored;
        fs::remove(tmp, ignored);
        throw Error("cannot write mesh file '" + path.string() + "'" +
                    (messages.text().empty() ? "" : ": " + messages.text()));
    }
}

} // namespace

std::size_t weld_identical_vertices(TriangleMesh& mesh) {
    struct Key {
        std::uint64_t x, y, z;
        bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
    };
    struct Hash {
        std::size_t operator()(const Key& k) const {
            std::uint64_t h = k.x * 0x9e3779b97f4a7c15ULL;
            h ^= k.y + 0x7f4a7c159e3779b9ULL + (h << 6) + (h >> 2);
            h ^= k.z + 0x94d049bb133111ebULL + (h << 6) + (h >> 2);
            return static_cast<std::size_t>(h);
        }
    };
    const auto bits = [](double v) {
        v += 0.0; // -0.0 and 0.0 are the same position
        std::uint64_t b;
        std::memcpy(&b, &v, sizeof b);
        return b;
    };
    std::unordered_map<Key, int, Hash> first;
    first.reserve(mesh.vertices.size());
    std::vector<int> remap(mesh.vertices.size());
    std::vector<Eigen::Vector3d> kept;
    kept.reserve(mesh.vertices.size());
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
        const Eigen::Vector3d& v = mesh.vertices[i];
        const auto [it, inserted] = first.try_emplace(Key{bits(v.x()), bits(v.y()), bits(v.z())},
                                                      static_cast<int>(kept.size()));
        if (inserted)
            kept.push_back(v);
        remap[i] = it->second;
    }
    const std::size_t removed = mesh.vertices.size() - kept.size();
    mesh.vertices = std::move(kept);
    std::vector<Eigen::Vector3i> faces;
    faces.reserve(mesh.faces.size());
    for (const Eigen::Vector3i& f : mesh.faces) {
        const Eigen::Vector3i g(remap[f[0]], remap[f[1]], remap[f[2]]);
        if (g[0] != g[1] && g[1] != g[2] && g[2] != g[0])
            faces.push_back(g);
    }
    mesh.faces = std::move(faces);
    return removed;
}

TriangleMesh read_mesh(const fs::path& path) {
    std::error_code ec;
    if (!fs::exists(path, ec))
        fail(path, "no such file");
    if (!fs::is_regular_file(path, ec))
        fail(path, "not a regular file");
    {
        std::ifstream probe(path, std::ios::binary);
        if (!probe)
            fail(path, "cannot open it for reading");
    }
    const std::string ext = lower_extension(path);
    vtkSmartPointer<vtkPolyData> data;
    if (ext == ".ply") {
        detail::check_ply_structure(path);
        data = read_with_vtk<vtkPLYReader>(path, "PLY");
    } else if (ext == ".obj") {
        data = read_with_vtk<vtkOBJReader>(path, "OBJ");
    } else if (ext == ".stl") {
        detail::check_stl_size(path);
        data = read_with_vtk<vtkSTLReader>(path, "STL");
    } else if (ext == ".off") {
        data = read_off(path);
    } else {
        fail(path, "unknown mesh format '" + ext + "' (expected .ply, .obj, .stl or .off)");
    }
    return to_mesh(data, path);
}

void write_mesh(const fs::path& path, const TriangleMesh& mesh) {
    const std::string what = "write_mesh '" + path.string() + "'";
    geom::validate_mesh(mesh, what.c_str());
    const std::string ext = lower_extension(path);
    if (ext != ".ply" && ext != ".obj")
        throw InvalidArgument(what + ": unknown mesh format '" + ext + "' (expected .ply or .obj)");
    // A name no other writer uses at the same time, in the target folder so that the rename
    // is atomic, ending in the lower-case extension (vtkPLYWriter appends ".ply" otherwise).
    static std::atomic<unsigned> counter{0};
    const fs::path tmp =
        path.parent_path() / ("." + path.stem().string() + ".tmp" + std::to_string(::getpid()) +
                              "-" + std::to_string(counter++) + ext);
    const vtkSmartPointer<vtkPolyData> data = to_polydata(mesh);
    if (ext == ".ply") {
        vtkNew<vtkPLYWriter> writer;
        writer->SetFileTypeToBinary();
        writer->SetDataByteOrderToLittleEndian();
        write_with_vtk(writer.Get(), data, tmp, path);
    } else {
        vtkNew<vtkOBJWriter> writer;
        write_with_vtk(writer.Get(), data, tmp, path);
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) {
        std::error_code ignored;
        fs::remove(tmp, ignored);
        throw Error("cannot write mesh file '" + path.string() + "': " + ec.message());
    }
}

} // namespace gcray::io
