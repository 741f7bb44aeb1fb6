/// Atomic file output: a file is written to a temporary file beside its target and renamed over
/// it only once complete, removed on failure or interrupt, so that an interrupted run never leaves
/// a truncated file that looks whole; and nothing existing is overwritten unless asked. No
/// dependency beyond POSIX (image output and saved scenes both write through it).
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>

namespace shell::io {

/// An output that cannot be written, with the path and the reason.
struct output_error : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// Throws unless `path` can be written: its folder exists, and it does not exist itself unless
/// `overwrite` is set.
inline void check_writable(const std::string& path, bool overwrite) {
    namespace fs = std::filesystem;
    const fs::path p(path);
    const fs::path folder = p.has_parent_path() ? p.parent_path() : fs::path(".");
    std::error_code ec;
    if (!fs::is_directory(folder, ec))
        throw output_error(path + ": folder " + folder.string() + " does not exist");
    if (fs::is_directory(p, ec)) throw output_error(path + ": is a folder");
    if (fs::exists(p, ec) && !overwrite)
        throw output_error(path + ": exists (use --force to overwrite it)");
}

namespace detail {

/// Temporary files being written now, for the signal handler to remove.
inline std::array<std::atomic<const char*>, 64> partial_files{};

/// What SIGINT, SIGTERM and SIGHUP did before remove_partial_files was installed.
inline struct sigaction previous_actions[3]{};
inline constexpr int interrupts[3] = {SIGINT, SIGTERM, SIGHUP};

extern "C" inline void remove_partial_files(int signal) {
    for (auto& slot : partial_files)
        if (const char* path = slot.load()) ::unlink(path);
    for (int k = 0; k < 3; ++k)
        if (interrupts[k] == signal) ::sigaction(signal, &previous_actions[k], nullptr);
    std::raise(signal);
}

/// Removes the temporary files if the process is interrupted (SIGINT, SIGTERM, SIGHUP), then
/// lets the signal do what it did before (the default, or the program's own handler); an ignored
/// signal stays ignored. Installed again wherever something has replaced it since.
inline void remove_partial_files_on_interrupt() {
    static std::mutex installing;
    const std::lock_guard lock(installing);
    for (int k = 0; k < 3; ++k) {
        struct sigaction now {
        }, before{};
        if (::sigaction(interrupts[k], nullptr, &before) != 0 || before.sa_handler == SIG_IGN ||
            before.sa_handler == remove_partial_files)
            continue;
        previous_actions[k] = before;
        now.sa_handler = remove_partial_files;
        sigemptyset(&now.sa_mask);
        ::sigaction(interrupts[k], &now, nullptr);
    }
}

/// A temporary file beside `path`, created here and named for this process alone (an existing
/// file of any name is never reused), registered for removal on interrupt.
class partial_file {
  public:
    explicit partial_file(const std::string& path) {
        remove_partial_files_on_interrupt();
        static std::atomic<unsigned> counter{0};
        for (int attempt = 0; attempt < 100; ++attempt) {
            name_ = path + "." + std::to_string(::getpid()) + "-" + std::to_string(counter++) +
                    ".partial";
            const int fd = ::open(name_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
            if (fd < 0 && errno == EEXIST) continue;
            if (fd < 0 || !(file_ = ::fdopen(fd, "wb"))) {
                if (fd >= 0) ::close(fd);
                throw output_error(path + ": cannot create " + name_ + ": " + std::strerror(errno));
            }
            for (auto& slot : partial_files) {
                const char* empty = nullptr;
                if (slot.compare_exchange_strong(empty, name_.c_str())) {
                    slot_ = &slot;
                    break;
                }
            }
            return;
        }
        throw output_error(path + ": cannot create a temporary file beside it");
    }
    ~partial_file() {
        if (file_) std::fclose(file_);
        if (slot_) slot_->store(nullptr);
        if (!kept_) ::unlink(name_.c_str());
    }
    partial_file(const partial_file&) = delete;
    partial_file& operator=(const partial_file&) = delete;

    std::FILE* get() const { return file_; }
    /// Closes the file; false if anything written did not reach it.
    bool close() {
        const bool flushed = std::ferror(file_) == 0;
        const bool closed = std::fclose(file_) == 0;
        file_ = nullptr;
        return flushed && closed;
    }
    /// Renames the closed file to `path`.
    void rename_to(const std::string& path) {
        if (std::rename(name_.c_str(), path.c_str()) != 0)
            throw output_error(path + ": cannot rename " + name_ +
                               " to it: " + std::strerror(errno));
        kept_ = true;
        if (slot_) slot_->store(nullptr);
        slot_ = nullptr;
    }

  private:
    std::string name_;
    std::FILE* file_ = nullptr;
    std::atomic<const char*>* slot_ = nullptr;
    bool kept_ = false;
};

} // namespace detail

/// Runs `write` on a temporary file beside `path` and renames it to `path` once `write` returned
/// and the file closed cleanly. On any failure, and on SIGINT, SIGTERM or SIGHUP, the temporary
/// file is removed: `path` is either absent, untouched, or complete.
inline void write_atomically(const std::string& path,
                             const std::function<void(std::FILE*)>& write) {
    detail::partial_file temporary(path);
    write(temporary.get());
    if (!temporary.close()) throw output_error(path + ": writing failed (disk full?)");
    temporary.rename_to(path);
}

} // namespace shell::io
