/// Writing 2-D float images (target shell::images; needs libpng): raw float32, MetaImage 2-D and
/// 8-bit windowed PNG. Every write is atomic — to a temporary file beside the target, renamed over
/// it only once complete, removed on failure or interrupt — so an interrupted run never leaves a
/// truncated image that looks whole; and nothing existing is overwritten unless asked.
#pragma once

#include <fcntl.h>
#include <png.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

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

/// Float32, little-endian, width x height, row 0 first.
inline void write_raw(const std::string& path, int width, int height, const float* pixels) {
    write_atomically(path, [&](std::FILE* f) {
        std::fwrite(pixels, sizeof(float), std::size_t(width) * std::size_t(height), f);
    });
}

/// A 2-D MetaImage (.mha), float, with the pixel spacing in mm.
inline void write_mha_2d(const std::string& path, int width, int height,
                         std::array<double, 2> spacing, const float* pixels) {
    write_atomically(path, [&](std::FILE* f) {
        std::fprintf(f,
                     "ObjectType = Image\nNDims = 2\nBinaryData = True\n"
                     "BinaryDataByteOrderMSB = False\nCompressedData = False\n"
                     "ElementSpacing = %.17g %.17g\nDimSize = %d %d\nElementType = MET_FLOAT\n"
                     "ElementDataFile = LOCAL\n",
                     spacing[0], spacing[1], width, height);
        std::fwrite(pixels, sizeof(float), std::size_t(width) * std::size_t(height), f);
    });
}

/// An 8-bit greyscale PNG.
inline void write_png(const std::string& path, int width, int height,
                      const std::vector<std::uint8_t>& pixels) {
    write_atomically(path, [&](std::FILE* file) {
        png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
        png_infop info = png ? png_create_info_struct(png) : nullptr;
        if (!png || !info || setjmp(png_jmpbuf(png))) {
            png_destroy_write_struct(&png, &info);
            throw output_error(path + ": libpng failed");
        }
        png_init_io(png, file);
        png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), 8, PNG_COLOR_TYPE_GRAY,
                     PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
        png_write_info(png, info);
        for (int r = 0; r < height; ++r)
            png_write_row(png, pixels.data() + std::size_t(r) * std::size_t(width));
        png_write_end(png, nullptr);
        png_destroy_write_struct(&png, &info);
    });
}

/// Float pixels windowed linearly from [lo, hi] to [0, 255] (NaN to 0).
inline std::vector<std::uint8_t> windowed(const std::vector<float>& pixels, float lo, float hi) {
    std::vector<std::uint8_t> out(pixels.size());
    const float scale = hi > lo ? 255.0f / (hi - lo) : 0.0f;
    for (std::size_t i = 0; i < pixels.size(); ++i) {
        const float v = std::isnan(pixels[i]) ? 0.0f : (pixels[i] - lo) * scale;
        out[i] = std::uint8_t(std::clamp(v, 0.0f, 255.0f) + 0.5f);
    }
    return out;
}

} // namespace shell::io
