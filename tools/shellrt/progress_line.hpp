/// Long work's progress on a terminal: each phase on a line of its own, and the views done on one
/// line rewritten in place ("shellrt: view 7/16, 2.9 views/s, 3 s left"), shown once the run has
/// taken a second, so that a quick run prints no count at all.
#pragma once

#include "shell/pipeline/job.hpp"

#include <chrono>
#include <cstdio>
#include <functional>
#include <string>
#include <utility>

namespace shell::rt {

class progress_line {
  public:
    using clock = std::chrono::steady_clock;

    /// Writes to `out`; `now` is the clock (a test's own).
    explicit progress_line(std::FILE* out, std::function<clock::time_point()> now = clock::now)
        : out_(out), now_(std::move(now)), start_(now_()), counted_from_(start_) {}
    progress_line(const progress_line&) = delete;
    progress_line& operator=(const progress_line&) = delete;
    ~progress_line() { end_line(); }

    /// The callbacks the pipeline calls; they refer to this object, which must outlive them.
    pipeline::progress_report report() {
        return {[this](const std::string& phase) { on_phase(phase); },
                [this](std::size_t done, std::size_t total) { on_count(done, total); }};
    }

  private:
    void on_phase(const std::string& phase) {
        end_line();
        std::fprintf(out_, "shellrt: %s\n", phase.c_str());
        std::fflush(out_);
    }

    void on_count(std::size_t done, std::size_t total) {
        const clock::time_point t = now_();
        if (done == 0) {
            counted_from_ = t;
            return;
        }
        if (t - start_ < std::chrono::seconds(1) && !open_) return;
        const double elapsed = std::chrono::duration<double>(t - counted_from_).count();
        const double rate = elapsed > 0.0 ? double(done) / elapsed : 0.0;
        std::string text = "view " + std::to_string(done) + "/" + std::to_string(total);
        if (rate > 0.0) {
            char tail[64];
            std::snprintf(tail, sizeof tail, ", %.3g views/s, %.0f s left", rate,
                          double(total - done) / rate);
            text += tail;
        }
        // \r back to the line's start, ESC[K clears what a longer earlier text left.
        std::fprintf(out_, "\rshellrt: %s\x1b[K", text.c_str());
        open_ = true;
        if (done == total) end_line();
        std::fflush(out_);
    }

    void end_line() {
        if (open_) std::fputc('\n', out_);
        open_ = false;
    }

    std::FILE* out_;
    std::function<clock::time_point()> now_;
    clock::time_point start_;
    clock::time_point counted_from_; ///< when the counted items began
    bool open_ = false;              ///< a count line waits for its end
};

} // namespace shell::rt
