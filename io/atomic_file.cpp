// All-or-nothing file writes (temporary sibling + fsync + rename) and whole-file reads.
#include "io/atomic_file.hpp"

#include "runtime/error.hpp"

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fcntl.h>
#include <unistd.h>

namespace gcray::io {

namespace fs = std::filesystem;

std::string read_file_bytes(const std::string& path) {
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (!fs::exists(st))
        throw InvalidArgument(path + ": no such file");
    if (!fs::is_regular_file(st))
        throw InvalidArgument(path + ": not a regular file");
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw InvalidArgument(path + ": cannot open for reading: " + std::strerror(errno));
    std::ostringstream bytes;
    bytes << in.rdbuf();
    if (in.bad())
        throw InvalidArgument(path + ": read error");
    return bytes.str();
}

namespace {

// Distinct temporary names for concurrent writers in one process (threads) and across processes.
std::string temporary_sibling(const fs::path& target) {
    static std::atomic<unsigned> counter{0};
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    return (dir / ("." + target.filename().string() + ".tmp-" + std::to_string(::getpid()) + "-" +
                   std::to_string(counter++)))
        .string();
}

// Writes everything or reports errno; retries short writes and EINTR.
bool write_all(int fd, const char* data, size_t size) {
    while (size > 0) {
        const ssize_t n = ::write(fd, data, size);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            return false;
        }
        data += n;
        size -= static_cast<size_t>(n);
    }
    return true;
}

} // namespace

void write_file_atomic(const std::string& path, const std::string& bytes) {
    const fs::path target(path);
    if (target.filename().empty())
        throw InvalidArgument(path + ": not a file name");
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
        throw InvalidArgument(path + ": folder " + dir.string() + " does not exist");
    if (fs::is_directory(target, ec))
        throw InvalidArgument(path + ": is a folder");

    const std::string temp = temporary_sibling(target);
    const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0)
        throw InvalidArgument(path + ": cannot create temporary file " + temp + ": " +
                              std::strerror(errno));
    const bool written = write_all(fd, bytes.data(), bytes.size()) && ::fsync(fd) == 0;
    const int write_errno = errno;
    const bool closed = ::close(fd) == 0;
    if (!written || !closed) {
        ::unlink(temp.c_str());
        throw InvalidArgument(path +
                              ": cannot write: " + std::strerror(written ? errno : write_errno));
    }
    if (::rename(temp.c_str(), path.c_str()) != 0) {
        const int rename_errno = errno;
        ::unlink(temp.c_str());
        throw InvalidArgument(path + ": cannot replace: " + std::strerror(rename_errno));
    }
}

void sync_folder(const std::string& dir) {
    const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0)
        throw InvalidArgument(dir + ": cannot open the folder to sync it: " + std::strerror(errno));
    const bool synced = ::fsync(fd) == 0 || errno == EINVAL;
    const int sync_errno = errno;
    ::close(fd);
    if (!synced)
        throw InvalidArgument(dir + ": cannot sync the folder: " + std::strerror(sync_errno));
}

} // namespace gcray::io

namespace gcray::io {

void write_folder_atomic(const fs::path& folder, bool overwrite,
                         const std::function<void(const fs::path& temp)>& write) {
    const bool exists = fs::exists(folder);
    if (exists && !overwrite)
        throw InvalidArgument(folder.string() + ": already exists (not overwritten)");
    const fs::path temp = temporary_sibling(folder);
    try {
        std::error_code ec;
        fs::create_directories(temp, ec);
        if (ec)
            throw InvalidArgument(temp.string() + ": cannot create folder: " + ec.message());
        write(temp);
        if (exists) {
            // Move the old folder aside first: rename cannot replace a non-empty folder.
            const fs::path old = temporary_sibling(folder.string() + ".old");
            fs::rename(folder, old, ec);
            if (ec)
                throw InvalidArgument(folder.string() + ": cannot replace: " + ec.message());
            fs::rename(temp, folder, ec);
            if (ec) {
                std::error_code back;
                fs::rename(old, folder, back);
                throw InvalidArgument(folder.string() +
                                      ": cannot move into place: " + ec.message());
            }
            fs::remove_all(old, ec);
        } else {
            fs::rename(temp, folder, ec);
            if (ec)
                throw InvalidArgument(folder.string() +
                                      ": cannot move into place: " + ec.message());
        }
    } catch (...) {
        std::error_code ec;
        fs::remove_all(temp, ec);
        throw;
    }
}

} // namespace gcray::io
