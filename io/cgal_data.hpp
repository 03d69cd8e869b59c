// Where the real-mesh test set lives (DESIGN.md section 7): the data archive of Debian's
// libcgal-demo, data/meshes/ inside. Docker-style images drop /usr/share/doc at install time, so
// scripts/install-deps.sh also unpacks the archive from the package into /var/cache/gcray.
#pragma once

#include <filesystem>
#include <optional>

namespace gcray::io {

// The first that exists of $GCRAY_CGAL_DATA, /usr/share/doc/libcgal-dev/data.tar.gz and
// /var/cache/gcray/cgal-data.tar.gz; nullopt when none does.
std::optional<std::filesystem::path> cgal_data_archive();

} // namespace gcray::io
