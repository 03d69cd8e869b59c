// Program building, build-log capture, and the in-memory and on-disk program caches.
#include "runtime/program_cache.hpp"

#include "runtime/error.hpp"
#include "runtime/hash.hpp"
#include "runtime/kernel_sources.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace gcray {
namespace fs = std::filesystem;

const char* base_build_options() {
    return "-cl-std=CL1.2";
}

DiskCachePolicy DiskCachePolicy::from_environment(const DeviceInfo& device) {
    DiskCachePolicy p;
    const char* mode = std::getenv("GCRAY_PROGRAM_CACHE");
    const std::string m = mode ? mode : "auto";
    if (m == "on")
        p.enabled = true;
    else if (m == "off" || m == "locks")
        p.enabled = false;
    else
        // PoCL's own cache (POCL_CACHE_DIR) still re-reads and links each program's LLVM
        // bitcode on clBuildProgram from source; loading gcray's binary skips that. Measured on
        // the README's reconstruct (6 photos, DDIM 1, AMD EPYC 2 cores, training beside it):
        // device set-up 0.27 -> 0.11 s and the first sampler step 1.0 -> 0.2 s.
        p.enabled = !device.is_nvidia();
    p.lock_builds = p.enabled || m == "locks";
    if (const char* dir = std::getenv("GCRAY_CACHE_DIR"); dir && *dir)
        p.directory = dir;
    else if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg)
        p.directory = std::string(xdg) + "/gcray";
    else if (const char* home = std::getenv("HOME"); home && *home)
        p.directory = std::string(home) + "/.cache/gcray";
    else
        p.enabled = p.lock_builds = false;
    return p;
}

ProgramCache::ProgramCache(const cl::Context& context, const DeviceInfo& device,
                           DiskCachePolicy disk)
    : context_(context), device_(device), disk_(std::move(disk)) {}

static std::string join_options(std::vector<std::string> defines) {
    std::sort(defines.begin(), defines.end());
    std::string opts = base_build_options();
    for (const std::string& d : defines)
        opts += " " + d;
    return opts;
}

std::string ProgramCache::key(const std::string& source,
                              const std::vector<std::string>& defines) const {
    return device_.platform_name + "|" + device_.name + "|" + device_.driver_version + "|" +
           hex64(fnv1a64(source)) + "|" + join_options(defines);
}

std::string ProgramCache::binary_path(const std::string& k) const {
    return (fs::path(disk_.directory) / (hex64(fnv1a64(k)) + ".clbin")).string();
}

std::string ProgramCache::lock_path(const std::string& k) const {
    return (fs::path(disk_.directory) / (hex64(fnv1a64(k)) + ".lock")).string();
}

namespace {

// An exclusive flock on a file, held for its lifetime (the kernel drops it if the process dies).
// A lock that cannot be taken (a read-only directory) leaves held() false: the caller then
// builds without it, as before there were locks.
class FileLock {
  public:
    explicit FileLock(const std::string& path) {
        std::error_code ec;
        fs::create_directories(fs::path(path).parent_path(), ec);
        fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
        if (fd_ >= 0 && ::flock(fd_, LOCK_EX) != 0) {
            ::close(fd_);
            fd_ = -1;
        }
    }
    FileLock(const FileLock&) = delete;
    FileLock& operator=(const FileLock&) = delete;
    ~FileLock() {
        if (fd_ >= 0) {
            ::flock(fd_, LOCK_UN);
            ::close(fd_);
        }
    }
    bool held() const { return fd_ >= 0; }

  private:
    int fd_ = -1;
};

} // namespace

const cl::Program& ProgramCache::get(const std::string& family,
                                     const std::vector<std::string>& defines) {
    return get_source(family, kernel_source(family), defines);
}

const cl::Program& ProgramCache::get_source(const std::string& label, const std::string& source,
                                            const std::vector<std::string>& defines) {
    const std::string k = key(source, defines);
    auto it = programs_.find(k);
    if (it != programs_.end()) {
        ++mem_hits_;
        return it->second;
    }
    const std::string options = join_options(defines);
    cl::Program p;
    if (disk_.enabled)
        p = load_binary(k, options);
    std::optional<FileLock> lock;
    if (p() == nullptr && disk_.lock_builds) {
        // Missing: take the key's lock and look again, since another process may have been
        // building it (a program takes seconds to compile, and a cold cache shared by parallel
        // processes would otherwise compile each program once per process). Without binaries,
        // the build below then finds the driver's cache filled by the one before.
        lock.emplace(lock_path(k));
        if (lock->held() && disk_.enabled)
            p = load_binary(k, options);
    }
    if (p() != nullptr) {
        ++disk_hits_;
    } else {
        p = build(label, source, options);
        ++builds_;
        if (disk_.enabled)
            store_binary(p, k);
    }
    return programs_.emplace(k, std::move(p)).first->second;
}

static std::string build_log(const cl::Program& p, const cl::Device& d) {
    std::string log;
    if (p.getBuildInfo(d, CL_PROGRAM_BUILD_LOG, &log) != CL_SUCCESS)
        return "(build log unavailable)";
    while (!log.empty() && (log.back() == '\0' || log.back() == '\n'))
        log.pop_back();
    return log;
}

cl::Program ProgramCache::build(const std::string& label, const std::string& source,
                                const std::string& options) {
    cl_int err = CL_SUCCESS;
    cl::Program p(context_, source, false, &err);
    GCRAY_CL_ERR(err, "cl::Program(source)");
    err = p.build(std::vector<cl::Device>{device_.device}, options.c_str());
    if (err != CL_SUCCESS) {
        const std::string log = build_log(p, device_.device);
        if (err == CL_BUILD_PROGRAM_FAILURE || err == CL_INVALID_BUILD_OPTIONS)
            throw BuildError(label, options, log);
        GCRAY_CL_ERR(err, ("cl::Program::build(" + label + ")").c_str());
    }
    return p;
}

cl::Program ProgramCache::load_binary(const std::string& k, const std::string& options) {
    std::ifstream in(binary_path(k), std::ios::binary);
    if (!in)
        return {};
    // The file starts with the full key so that a hash collision can never load a wrong binary.
    std::string stored_key;
    std::getline(in, stored_key, '\0');
    if (stored_key != k)
        return {};
    std::vector<unsigned char> bin((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
    if (bin.empty())
        return {};
    std::vector<cl_int> status;
    cl_int err = CL_SUCCESS;
    cl::Program p(context_, std::vector<cl::Device>{device_.device}, cl::Program::Binaries{bin},
                  &status, &err);
    if (err != CL_SUCCESS || status.empty() || status[0] != CL_SUCCESS)
        return {}; // a stale or foreign binary: rebuild from source
    if (p.build(std::vector<cl::Device>{device_.device}, options.c_str()) != CL_SUCCESS)
        return {};
    return p;
}

void ProgramCache::store_binary(const cl::Program& p, const std::string& k) {
    std::vector<std::vector<unsigned char>> binaries;
    if (p.getInfo(CL_PROGRAM_BINARIES, &binaries) != CL_SUCCESS || binaries.empty() ||
        binaries[0].empty())
        return;
    const std::vector<unsigned char>& bin = binaries[0];
    // A cache write that fails is not an error: the program is built and in memory already.
    std::error_code ec;
    fs::create_directories(disk_.directory, ec);
    const fs::path path = binary_path(k);
    const fs::path tmp = path.string() + ".tmp" + std::to_string(::getpid());
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out)
            return;
        out.write(k.c_str(), static_cast<std::streamsize>(k.size() + 1));
        out.write(reinterpret_cast<const char*>(bin.data()),
                  static_cast<std::streamsize>(bin.size()));
        if (!out) {
            out.close();
            fs::remove(tmp, ec);
            return;
        }
    }
    fs::rename(tmp, path, ec);
    if (ec)
        fs::remove(tmp, ec);
}

} // namespace gcray
