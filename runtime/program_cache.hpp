// Builds OpenCL programs once per (device, driver, source hash, sorted options) and keeps them.
#pragma once

#include "runtime/cl.hpp"
#include "runtime/device.hpp"

#include <cstddef>
#include <map>
#include <string>
#include <vector>

namespace gcray {

// Where compiled binaries are kept between runs for drivers that keep none of their own.
struct DiskCachePolicy {
    bool enabled = false;     // store and load program binaries in `directory`
    bool lock_builds = false; // a process building a program holds its key's lock file there
    std::string directory;
    // From the environment: GCRAY_PROGRAM_CACHE=on|off|locks|auto and GCRAY_CACHE_DIR (default
    // $XDG_CACHE_HOME/gcray or ~/.cache/gcray).
    //   on     binaries and locks;
    //   locks  no binaries, but one process at a time builds a program (the others then build it
    //          from the driver's own cache, which the first one filled);
    //   off    nothing on disk;
    //   auto   off for NVIDIA, which has its compute cache; on elsewhere, PoCL included: its
    //          POCL_CACHE_DIR keeps compiled kernels but a build from source still links the
    //          program's bitcode.
    // On PoCL, reading a binary back (to store it) compiles a generic work-group function of
    // every kernel in the program, which a cold run never uses: `locks` is the cheaper mode for
    // one-off cold runs such as CI's test suite (scripts/test.sh).
    static DiskCachePolicy from_environment(const DeviceInfo& device);
};

class ProgramCache {
  public:
    ProgramCache(const cl::Context& context, const DeviceInfo& device, DiskCachePolicy disk);
    ProgramCache(const ProgramCache&) = delete;
    ProgramCache& operator=(const ProgramCache&) = delete;

    // The program for a kernel family built with these -D options (any order; they are sorted).
    const cl::Program& get(const std::string& family, const std::vector<std::string>& defines);

    // Builds arbitrary source (label names it in errors). Throws BuildError with the log.
    const cl::Program& get_source(const std::string& label, const std::string& source,
                                  const std::vector<std::string>& defines);

    std::size_t builds() const { return builds_; }        // compiled from source
    std::size_t disk_hits() const { return disk_hits_; }  // loaded from the on-disk cache
    std::size_t memory_hits() const { return mem_hits_; } // served from memory
    const DiskCachePolicy& disk_policy() const { return disk_; }

    // The cache key for a source and option set; exposed so tests can check its properties.
    std::string key(const std::string& source, const std::vector<std::string>& defines) const;
    // The on-disk files of a key: its binary and the lock a builder of it holds, so that
    // processes sharing the directory (parallel tests, batch jobs on a cold cache) build each
    // program once: the others wait on the lock and load the binary.
    std::string binary_path(const std::string& key) const;
    std::string lock_path(const std::string& key) const;

  private:
    cl::Program build(const std::string& label, const std::string& source,
                      const std::string& options);
    cl::Program load_binary(const std::string& key, const std::string& options);
    void store_binary(const cl::Program& program, const std::string& key);

    cl::Context context_;
    DeviceInfo device_;
    DiskCachePolicy disk_;
    std::map<std::string, cl::Program> programs_;
    std::size_t builds_ = 0, disk_hits_ = 0, mem_hits_ = 0;
};

// The build options gcray passes in front of a program's -D defines.
const char* base_build_options();

} // namespace gcray
