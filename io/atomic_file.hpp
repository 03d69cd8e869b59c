// Whole-file reads and all-or-nothing writes shared by the io/ formats: a write goes to a temporary
// file in the target's own folder and is renamed over the target, so a crash or a full disk never
// leaves a half-written file under the final name (DESIGN.md section 11).
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace gcray::io {

// The bytes of `path`. Throws InvalidArgument naming the file when it does not exist, is not a
// regular file, or cannot be read.
std::string read_file_bytes(const std::string& path);

// Replaces `path` with `bytes` atomically: write + fsync a temporary sibling, then rename(2). The
// folder must exist. Throws InvalidArgument naming the file on any failure; the temporary file is
// removed and an existing `path` is left as it was.
void write_file_atomic(const std::string& path, const std::string& bytes);

// fsync of a folder: makes a rename into it (write_file_atomic) and removals from it survive a
// power cut, for files a run must find again (training checkpoints). Throws InvalidArgument naming
// the folder; a file system that cannot sync folders (EINVAL) is not an error.
void sync_folder(const std::string& dir);

// Fills a folder all or nothing: `write` is given a new temporary sibling of `folder` to fill, and
// once it returns the sibling is renamed to `folder` (an existing `folder` is moved aside first and
// removed after, when `overwrite`; otherwise it is an error). If `write` throws, the temporary
// folder is removed and the exception passed on, so nothing is left under the final name and an
// old folder is kept. Throws InvalidArgument naming the folder when it cannot be put in place.
void write_folder_atomic(const std::filesystem::path& folder, bool overwrite,
                         const std::function<void(const std::filesystem::path& temp)>& write);

} // namespace gcray::io
