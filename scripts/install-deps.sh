#!/usr/bin/env bash
# Installs the Debian 12 packages gcray builds and tests with. Idempotent: only what is missing
# is installed, and apt-get update runs only when something is. --kernels-only installs just
# what runtime/ + kernels/ + their tests need (OpenCL and a compiler).
set -euo pipefail

# oclgrind: the simulator scripts/test-oclgrind.sh runs the kernel tests on (access and race checks).
core=(cmake make g++ ccache pkg-config ocl-icd-opencl-dev opencl-c-headers opencl-clhpp-headers clinfo
      libgtest-dev oclgrind)
icd=(pocl-opencl-icd)
# python3-torch, python3-numpy: only for the PyTorch reference checks in tests/reference/.
# libcgal-demo: its data.tar.gz holds the real-mesh test set (DESIGN.md section 7).
full=(libopenblas-dev libclblast-dev libeigen3-dev libopencv-dev nlohmann-json3-dev libvtk9-dev colmap
      libcgal-dev libcgal-demo libtomlplusplus-dev python3-torch python3-numpy)

want=("${core[@]}")
# On a machine that already has a vendor ICD (e.g. a GPU node) PoCL is still useful as the
# reference device, so it is always installed.
want+=("${icd[@]}")
if [[ "${1:-}" != "--kernels-only" ]]; then
  want+=("${full[@]}")
fi

missing=()
for p in "${want[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

sudo=""
if [[ $(id -u) -ne 0 ]]; then
  sudo="sudo"
fi
if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#want[@]} packages present"
else
  if [[ -n "$sudo" ]] && ! command -v sudo >/dev/null; then
    echo "install-deps: need root or sudo to install: ${missing[*]}" >&2
    exit 1
  fi
  echo "install-deps: installing ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The real-mesh test set is libcgal-demo's /usr/share/doc/libcgal-dev/data.tar.gz; images that
# drop /usr/share/doc at install time (Docker's minimal ones) lose it, so it is unpacked from the
# package itself into /var/cache/gcray (io/cgal_data.hpp looks there too).
cgal_doc=/usr/share/doc/libcgal-dev/data.tar.gz
cgal_cache=/var/cache/gcray/cgal-data.tar.gz
if [[ "${1:-}" != "--kernels-only" && ! -f "$cgal_doc" && ! -f "$cgal_cache" ]]; then
  unpack=$(mktemp -d)
  if (cd "$unpack" && apt-get download libcgal-demo >/dev/null 2>&1) &&
     dpkg-deb -x "$unpack"/libcgal-demo_*.deb "$unpack/root" &&
     [[ -f "$unpack/root$cgal_doc" ]]; then
    $sudo mkdir -p "$(dirname "$cgal_cache")"
    $sudo cp "$unpack/root$cgal_doc" "$cgal_cache"
    echo "install-deps: CGAL's mesh data unpacked to $cgal_cache"
  else
    echo "install-deps: warning: could not unpack CGAL's mesh data (the real-mesh tests will skip)" >&2
  fi
  rm -rf "$unpack"
fi
